import numpy as np
import pytest

import backends
from conftest import lying_pose


def _hold(spec, n):
    return np.tile(spec.arr("default_joint_pos"), (n, 1)), np.zeros((n, len(spec.wheel_joints)))


def test_hover_at_mg(biped):
    """An upward base force of exactly m g keeps the robot with PD-locked joints hovering."""
    be = backends.make("mujoco", biped, "flat", 2)
    n = 2
    pos = np.array([[0, 0, 2.0], [0, 0, 2.0]])
    quat = np.tile([1.0, 0, 0, 0], (n, 1))
    be.reset(np.arange(n), pos, quat, np.tile(biped.default_joint_pos, (n, 1)))
    q, w = _hold(biped, n)
    f = np.zeros((n, 3))
    f[0, 2] = be.total_mass * 9.81     # env 0 hovers, env 1 falls
    for _ in range(10):   # 0.2 s
        be.step(q, w, (f, np.zeros((n, 3))))
    st = be.state()
    assert np.isclose(st.base_lin_vel[1, 2], -9.81 * 0.2, atol=0.02)   # env 1: free fall
    for _ in range(40):   # 1 s in all
        be.step(q, w, (f, np.zeros((n, 3))))
    st = be.state()
    assert abs(st.base_lin_vel[0, 2]) < 0.02           # hover: vertical acceleration ~ 0
    assert abs(st.base_pos[0, 2] - 2.0) < 0.02


def test_dropped_on_back_rests_lying(biped):
    be = backends.make("mujoco", biped, "flat", 3)
    pos, quat, q = lying_pose(biped, 3)
    be.reset(np.arange(3), pos, quat, q)
    hold, w = _hold(biped, 3)
    for _ in range(150):   # 3 s
        be.step(hold, w)
    st = be.state()
    assert np.all(st.base_pos[:, 2] < 0.3)
    assert np.all(st.trunk_contact)
    assert np.all(np.abs(st.base_lin_vel) < 0.05)
    assert st.contact_forces.shape == (3, 2, 3)


def test_contact_force_standing_on_wheels(biped):
    """Held upright above the wheels by a vertical support force of half its weight, the
    wheels carry the other half (world-frame force of the ground on the wheel)."""
    be = backends.make("mujoco", biped, "flat", 1)
    be.reset([0], np.array([[0, 0, 0.755]]), np.array([[1.0, 0, 0, 0]]), np.array([biped.default_joint_pos]))
    hold, w = _hold(biped, 1)
    mg = be.total_mass * 9.81
    from ftsr_bench.force import upright_rotation_vector
    for _ in range(20):
        f = np.array([[0, 0, 0.5 * mg]])
        st = be.state()
        # an attitude-hold torque keeps the base upright for the 0.4 s of the check
        tq = 60 * upright_rotation_vector(st.base_quat) - 6 * st.base_ang_vel
        be.step(hold, w, (f, tq))
    st = be.state()
    assert np.isclose(st.contact_forces[0, :, 2].sum(), 0.5 * mg, rtol=0.05)


def test_randomize_only_targets(biped):
    be = backends.make("mujoco", biped, "flat", 4)
    be.randomize([1, 3], {"friction": np.array([0.3, 1.5]), "base_mass_offset": np.array([1.0, -0.1]),
                          "kp_scale": np.array([1.05, 0.95]), "motor_strength": np.array([0.9, 0.85]),
                          "base_com_offset": np.array([[0.01, 0, 0], [0, 0.01, 0]]),
                          "restitution": np.array([0.3, 1.0])})
    b = be.batch
    fr = b.expanded("geom_friction")[:, be.robot_geoms, 0]
    assert np.allclose(fr[0], 1.0) and np.allclose(fr[2], 1.0)
    assert np.allclose(fr[1], 0.3) and np.allclose(fr[3], 1.5)
    mass = b.expanded("body_mass")[:, be.base_id]
    assert np.allclose(mass, [14.793, 15.793, 14.793, 14.693])
    assert np.allclose(be.act.kp[[0, 2]], biped.kp) and np.allclose(be.act.kp[1], np.array(biped.kp) * 1.05)
    assert np.allclose(be.act.strength[:, 0], [1, 0.9, 1, 0.85])
    sr = b.expanded("geom_solref")[:, be.robot_geoms, 1]
    assert np.allclose(sr[[0, 2]], 1.0) and np.allclose(sr[1], 1.0) and np.allclose(sr[3], 0.5)
    with pytest.raises(ValueError, match="valid choices"):
        be.randomize([0], {"gravity": np.array([1.0])})


def test_render_not_blank(biped):
    be = backends.make("mujoco", biped, "flat", 1)
    pos, quat, q = lying_pose(biped, 1)
    be.reset([0], pos, quat, q)
    img = be.render(0, 160, 120)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 10     # not a blank frame
    # the robot (orange torso) is in view
    r, g, b = (img[..., k].astype(float) for k in range(3))
    orange = (r > 90) & (r > 1.25 * g) & (g > 1.4 * b)
    assert orange.sum() > 50


def test_bad_backend_name(biped):
    with pytest.raises(ValueError, match="valid choices: mujoco, pybullet"):
        backends.make("mujocoo", biped, "flat", 1)
