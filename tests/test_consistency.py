"""MuJoCo vs PyBullet: the same spec, PD law and forces give the same physics. Tolerances and
their reasons are stated by each check (ftsr_bench/consistency.py)."""
import numpy as np
import pytest

import backends
from ftsr_bench.config import TaskConfig
from ftsr_bench.consistency import format_report, run_checks


@pytest.fixture(scope="module")
def report():
    return run_checks("wheeled_biped")


def test_all_checks_pass(report):
    failed = [c["name"] for c in report["checks"] if not c["passed"]]
    assert not failed, format_report(report)
    names = " ".join(c["name"] for c in report["checks"])
    for key in ("masses", "inertias", "limits", "free fall", "settle", "PD step", "hover", "wheels",
                "contact force"):
        assert key in names


def test_report_states_gaps_and_reasons(report):
    for c in report["checks"]:
        assert c["why"] and c["tolerance"] >= 0 and np.isfinite(c["gap"])
    text = format_report(report)
    assert "all passed" in text and "MuJoCo-only" not in text
    # a MuJoCo-only robot's report says why its PyBullet checks are not a bug to chase
    g1_text = format_report({"robot": "g1_23dof", "checks": report["checks"][:1], "passed": False})
    assert "g1_23dof is MuJoCo-only (robots.TASK_BACKENDS): PyBullet has no joint armature" in g1_text


def test_pybullet_backend_protocol(biped):
    be = backends.make("pybullet", biped, "mixed", 3, num_workers=2)
    try:
        pos, _ = be.terrain.spawn_points(3)
        quat = np.tile([1.0, 0, 0, 0], (3, 1))
        be.reset(np.arange(3), pos + [0, 0, 0.3], quat, np.tile(biped.default_joint_pos, (3, 1)))
        be.randomize([1], {"friction": np.array([0.5]), "base_mass_offset": np.array([1.0])})
        for _ in range(50):
            be.step(np.tile(biped.default_joint_pos, (3, 1)), np.zeros((3, 2)))
        st = be.state()
        assert st.base_pos.shape == (3, 3) and st.base_quat.shape == (3, 4)
        assert np.allclose(np.linalg.norm(st.base_quat, axis=1), 1.0)
        # resting on the terrain: on its own tile, near the ground height there
        ground = be.terrain.height_at(st.base_pos[:, 0], st.base_pos[:, 1])
        assert np.all(st.base_pos[:, 2] - ground < 0.5) and np.all(st.base_pos[:, 2] - ground > 0.0)
        img = be.render(2, 96, 72)
        assert img.shape == (72, 96, 3) and img.std() > 5
    finally:
        be.close()


def test_pybullet_joint_readout_is_never_stale(biped):
    """The worker reads the joints once per substep, after stepping, and reuses that read for
    the next PD torque and for state(): a reset or a snapshot restore must drop it."""
    n = 2
    be = backends.make("pybullet", biped, "flat", n, num_workers=1)
    try:
        pos, _ = be.terrain.spawn_points(n)
        quat = np.tile([1.0, 0, 0, 0], (n, 1))
        q0 = np.tile(biped.default_joint_pos, (n, 1))
        be.reset(np.arange(n), pos + [0, 0, 0.3], quat, q0)
        hold = (q0, np.zeros((n, 2)))
        for _ in range(20):
            be.step(*hold)
        snap = be.get_state()
        for _ in range(10):
            be.step(*hold)
        after = be.state()
        # a reset moves the joints: state() shows the reset values, not the last substep's read
        bent = q0 + 0.3 * np.sign(np.arange(q0.shape[1]) % 2 - 0.5)
        be.reset([1], pos[1:] + [0, 0, 0.3], quat[1:], bent[1:])
        st = be.state()
        assert np.allclose(st.joint_pos[1], bent[1], atol=1e-9)
        assert np.allclose(st.joint_vel[1], 0.0, atol=1e-9)
        # a restored snapshot replays the same 10 steps exactly (the PD law sees restored joints)
        be.set_state(snap)
        for _ in range(10):
            be.step(*hold)
        again = be.state()
        assert np.array_equal(again.joint_pos, after.joint_pos)
        assert np.array_equal(again.base_pos, after.base_pos)
    finally:
        be.close()


@pytest.mark.parametrize("terrain", ["flat", "slope"])
def test_pybullet_robots_sharing_a_tile_do_not_interact(biped, terrain):
    """A worker's robots share one world, each in its own slot (shifted, with its own ground
    patch): four envs dropped on the same tile in the same state move alike and are reported at
    the tile, in terrain coordinates. On flat ground they agree to rounding; on a heightfield
    the slots' different world coordinates round the triangle contacts differently, and contact
    amplifies that (measured ~1e-4 m after 0.4 s, ~1e-3 m after 1.2 s)."""
    n = 4
    be = backends.make("pybullet", biped, terrain, n, num_workers=1, env_tiles=[2] * n)
    try:
        centre = be.terrain.tile_centres()[2]
        pos = np.tile([centre[0], centre[1], be.terrain.height_at(centre[0], centre[1]) + 0.4], (n, 1))
        quat = np.tile([0.7071068, 0.7071068, 0, 0], (n, 1))   # on its side
        q0 = np.tile(biped.default_joint_pos, (n, 1))
        be.reset(np.arange(n), pos, quat, q0)
        for _ in range(60):
            be.step(q0, np.zeros((n, 2)))
        st = be.state()
        tol = 1e-9 if terrain == "flat" else 5e-3
        assert np.abs(st.base_pos - st.base_pos[0]).max() < tol, st.base_pos
        assert np.abs(st.joint_pos - st.joint_pos[0]).max() < 20 * tol
        assert np.linalg.norm(st.base_pos[0, :2] - centre) < 1.0
        ground = be.terrain.height_at(st.base_pos[:, 0], st.base_pos[:, 1])
        assert np.all(np.abs(st.base_pos[:, 2] - ground) < 0.4)
        assert np.all(np.linalg.norm(st.foot_pos[..., :2] - st.base_pos[:, None, :2], axis=-1) < 1.0)
    finally:
        be.close()


def test_pybullet_bad_urdf(biped, tmp_path):
    import dataclasses
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='base_link'>")
    spec = dataclasses.replace(biped, urdf_path=str(bad))
    with pytest.raises(ValueError, match="could not load"):
        backends.make("pybullet", spec, "flat", 1, num_workers=1)


def test_restitution_bounce_under_the_papers_rule(biped):
    """Restitution is where the two contact models differ most: PyBullet applies e as a real
    coefficient of restitution (its product with the 1.0 ground), MuJoCo only as the contact's
    damping ratio (soft contact, no rebound velocity). A lying robot dropped from 0.55 m above its
    rest height regains (measured) MuJoCo 2 / 2.5 / 5 cm at e = 0.15 / 0.5 / 1.0, PyBullet 4 / 12 /
    27 cm: close at 0.15 (the lowest contact value of the paper's rule, e / 2), higher at its
    highest, 0.5, and at the robot-only rule's e = 1.0 PyBullet is still bouncing (~9 cm) 1 to 2 s
    after the drop. Tolerances: 3 cm where the models agree, bounds elsewhere."""
    from ftsr_bench.consistency import drop_rebound
    reb, late = {}, {}
    for name in ("mujoco", "pybullet"):
        kw = {"num_workers": 1} if name == "pybullet" else {}
        be = backends.make(name, biped, "flat", 3, **kw)
        try:
            reb[name], late[name] = drop_rebound(be, biped, [0.15, 0.5, 1.0])
        finally:
            be.close()
    assert np.all(reb["mujoco"] < 0.08) and np.all(late["mujoco"] < 0.01), (reb, late)
    assert abs(reb["pybullet"][0] - reb["mujoco"][0]) < 0.03, reb
    assert reb["pybullet"][1] < 0.2 and late["pybullet"][1] < 0.02, (reb, late)
    assert late["pybullet"][2] > 0.04, late


@pytest.mark.parametrize("name", ["mujoco", "pybullet"])
def test_randomized_friction_is_the_contact_friction(biped, name):
    """Both backends apply the friction they are given to the robot-ground contact (whatever
    their combine rule), so the task's DR friction means the same in both: a lying robot pushed
    with 0.5 m g slides at mu = 0.1 and holds at mu = 1.7."""
    from conftest import lying_pose
    n = 2
    kw = {"num_workers": 1} if name == "pybullet" else {}
    be = backends.make(name, biped, "flat", n, **kw)
    try:
        pos, quat, q = lying_pose(biped, n)
        be.reset(np.arange(n), pos, quat, q)
        hold = np.tile(biped.arr("default_joint_pos"), (n, 1))
        wheels = np.zeros((n, len(biped.wheel_joints)))
        for _ in range(100):   # settle, 2 s
            be.step(hold, wheels)
        be.randomize(np.arange(n), {"friction": np.array([0.1, 1.7])})
        x0 = be.state().base_pos[:, 0].copy()
        push = np.zeros((n, 3))
        push[:, 0] = 0.5 * be.total_mass * 9.81
        for _ in range(25):    # 0.5 s
            be.step(hold, wheels, (push, np.zeros((n, 3))))
        dx = be.state().base_pos[:, 0] - x0
        assert dx[0] > 0.2 and abs(dx[1]) < 0.02, dx
    finally:
        be.close()


def test_pybullet_loads_the_tiles_the_task_spawns_on():
    """PyBullet loads each env's own tile only; with the evaluation's spawn layout (blocks of
    four envs per tile) every env still lies on ground it can touch (the lowest body point
    rests on the local heightfield, not below it)."""
    from ftsr_bench.evaluate import eval_config
    from ftsr_bench.task import FallRecoveryTask
    cfg = eval_config(TaskConfig(terrain="flat+slope"), "pybullet", "flat+slope", 16, 0)
    task = FallRecoveryTask(cfg)
    try:
        assert task.backend.tile_of_env.tolist() == task.tile.tolist()
        assert len(set(task.tile.tolist())) == 4
        for _ in range(100):   # 2 s, zero action: lying on the ground
            task.step(np.zeros((16, task.action_dim)))
        st = task.backend.state()
        ground = task.terrain.height_at(st.base_pos[:, 0], st.base_pos[:, 1])
        gap = st.base_pos[:, 2] - ground
        assert np.all(gap > 0.0) and np.all(gap < 0.4), gap
    finally:
        task.backend.close()


@pytest.mark.parametrize("name", ["mujoco", "pybullet"])
def test_both_backends_refuse_the_same_bad_resets(biped, name):
    """One pose row for two ids was broadcast by MuJoCo and an IndexError in PyBullet; an id out
    of range was skipped by PyBullet; a zero quaternion or a NaN position went to the engine."""
    kw = {"num_workers": 1} if name == "pybullet" else {}
    be = backends.make(name, biped, "flat", 2, **kw)
    try:
        pos = np.tile([0.0, 0.0, 0.5], (2, 1))
        quat, q = np.tile([1.0, 0, 0, 0], (2, 1)), np.tile(biped.default_joint_pos, (2, 1))
        ids = np.arange(2)
        cases = [((ids, pos[:1], quat, q), r"base_pos shape \(1, 3\), expected \(2, 3\)"),
                 ((np.array([5]), pos[:1], quat[:1], q[:1]), r"env_ids must be in \[0, 2\), got 5 .. 5"),
                 ((np.array([1, 1]), pos, quat, q), "env_ids must be distinct"),
                 ((ids, pos, np.zeros((2, 4)), q), "base_quat norms 0 .. 0; valid: unit quaternions"),
                 ((ids, np.full((2, 3), np.nan), quat, q), "base_pos is not finite"),
                 ((ids, pos, quat, q[:, :5]), r"joint_pos shape \(2, 5\), expected \(2, 8\)")]
        for args, msg in cases:
            with pytest.raises(ValueError, match=msg):
                be.reset(*args)
        be.reset(ids, pos, quat, q)   # the valid reset still works
        np.testing.assert_allclose(be.state().base_pos, pos, atol=1e-6)
    finally:
        be.close()


def test_assist_wrench_is_not_trunk_contact_on_g1():
    """MuJoCo's cfrc_ext includes xfrc_applied; the backend subtracts it per trunk body. G1's
    first trunk link is not its base (pelvis_contour_link vs pelvis), so a base wrench in the air
    must not read as a trunk touching the ground (it did while only the first trunk body's
    entry had the base wrench subtracted)."""
    import robots
    g1 = robots.get("g1_23dof")
    be = backends.make("mujoco", g1, "flat", 2)
    be.reset(np.arange(2), np.array([[0.0, 0, 2.0], [3.0, 0, 2.0]]), np.tile([1.0, 0, 0, 0], (2, 1)),
             np.tile(g1.default_joint_pos, (2, 1)))
    f = np.zeros((2, 3))
    f[:, 2] = 300.0
    for _ in range(3):
        be.step(np.tile(g1.default_joint_pos, (2, 1)), np.zeros((2, len(g1.wheel_joints))),
                (f, np.zeros((2, 3))))
    assert not be.state().trunk_contact.any()
