from pathlib import Path

import mujoco
import numpy as np

import backends
import robots
from robots import make_wheeled_biped_urdf as gen


def test_wheeled_biped_published_facts(biped):
    assert biped.joint_names == (
        "left_hip_joint", "left_femur_joint", "left_tibia_joint", "left_wheel_joint",
        "right_hip_joint", "right_femur_joint", "right_tibia_joint", "right_wheel_joint")
    assert biped.wheel_joints == ("left_wheel_joint", "right_wheel_joint")
    be = backends.make("mujoco", biped, "flat", 1)
    assert abs(be.total_mass - 27.67) / 27.67 < 0.01
    m = be.model
    # link masses as published
    for link, mass in (("base_link", 14.793), ("left_hip_link", 1.728), ("left_femur_link", 2.79),
                       ("left_tibia_link", 1.05), ("left_wheel_link", 0.87)):
        assert np.isclose(m.body_mass[m.body(link).id], mass)
    # limits and efforts
    lo, hi = m.jnt_range[m.joint("right_hip_joint").id]
    assert np.allclose((lo, hi), (-0.5236, 0.7854))   # mirrored
    assert np.allclose(m.jnt_range[m.joint("left_tibia_joint").id], (-2.5045, 0.0873))
    assert biped.effort_limit[3] == 40.0 and biped.effort_limit[0] == 120.0


def test_wheeled_biped_default_pose_height(biped):
    """With the default pose the wheels touch the ground when the base is at ~0.75 m."""
    be = backends.make("mujoco", biped, "flat", 1)
    d = mujoco.MjData(be.model)
    d.qpos[2] = biped.nominal_height
    d.qpos[3] = 1.0
    d.qpos[be.qadr] = biped.default_joint_pos
    mujoco.mj_kinematics(be.model, d)
    wheel_z = d.xpos[be.foot_ids, 2]
    assert np.allclose(wheel_z, biped.wheel_radius, atol=0.01)


def test_urdf_is_generator_output():
    assert gen.URDF_PATH.read_text() == gen.build()


def test_inertias_physical():
    ixx, iyy, izz = gen.box_inertia(2.0, 0.1, 0.2, 0.3)
    assert np.isclose(ixx, 2 / 12 * (0.04 + 0.09)) and np.isclose(izz, 2 / 12 * (0.01 + 0.04))
    it, ia, _ = gen.cylinder_inertia_y(0.87, 0.09, 0.04)
    assert np.isclose(ia, 0.87 * 0.09 ** 2 / 2)
    a, b, c = gen.capsule_inertia_z(1.0, 0.03, 0.3)
    assert a + b >= c and a > c   # triangle inequality, slender body


def test_g1_has_23_actuated_joints():
    g1 = robots.get("g1_23dof")
    assert g1.num_joints == 23
    for locked in ("waist_roll_joint", "waist_pitch_joint", "left_wrist_pitch_joint", "right_wrist_yaw_joint"):
        assert locked not in g1.joint_names
    assert "package://" not in Path(g1.urdf_path).read_text()
    be = backends.make("mujoco", g1, "flat", 1)
    assert be.model.nu == 23
    hinge = [be.model.joint(i).name for i in range(be.model.njnt) if be.model.jnt_type[i] == 3]
    assert len(hinge) == 23


def test_unknown_robot():
    import pytest
    with pytest.raises(ValueError, match="valid choices: wheeled_biped, g1_23dof"):
        robots.get("atlas")


def test_an_overridden_spec_is_seen_inside_the_block_and_restored_after():
    import pytest

    from ftsr_bench.config import TaskConfig
    from ftsr_bench.task import FallRecoveryTask
    base = robots.get("wheeled_biped")
    no_droop = robots.droop_free(base)
    fast = no_droop["velocity_limit"]
    assert len(fast) == len(base.velocity_limit) == 8
    with robots.overridden("wheeled_biped", **no_droop):
        task = FallRecoveryTask(TaskConfig(num_envs=2, randomize=False))
        assert task.spec.velocity_limit == fast and np.all(np.isinf(task.backend.act.vmax))
    assert robots.get("wheeled_biped") is base and base.velocity_limit[0] == 15.0
    with pytest.raises(RuntimeError), robots.overridden("wheeled_biped", effort_limit=(1.0,) * 8):
        raise RuntimeError
    assert robots.get("wheeled_biped") is base
