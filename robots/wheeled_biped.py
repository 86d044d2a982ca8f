"""The wheeled biped's RobotSpec (published JiaRan facts, docs/reference.md)."""
from __future__ import annotations

from .make_wheeled_biped_urdf import URDF_PATH
from .spec import RobotSpec

JOINTS = ("left_hip_joint", "left_femur_joint", "left_tibia_joint", "left_wheel_joint",
          "right_hip_joint", "right_femur_joint", "right_tibia_joint", "right_wheel_joint")


def spec() -> RobotSpec:
    leg_kp, leg_kd = (80.4, 101.4, 101.7), (3.5, 2.5, 2.5)
    side = lambda leg, wheel: tuple(leg) + (wheel,)  # noqa: E731
    return RobotSpec(
        name="wheeled_biped",
        urdf_path=str(URDF_PATH),
        base_link="base_link",
        joint_names=JOINTS,
        wheel_joints=("left_wheel_joint", "right_wheel_joint"),
        default_joint_pos=side((0.0, 0.4, -0.8), 0.0) * 2,
        kp=side(leg_kp, 0.0) * 2,
        kd=side(leg_kd, 1.0) * 2,                 # wheels: tau = 1.0 (v* - qdot)
        effort_limit=side((120.0,) * 3, 40.0) * 2,
        velocity_limit=side((15.0,) * 3, 25.0) * 2,
        action_scale=side((0.2, 0.6, 0.6), 10.0) * 2,  # wheel |a| = 1 -> 10 rad/s ~ 0.9 m/s
        armature=side((0.02,) * 3, 0.01) * 2,
        damping=side((0.1,) * 3, 0.02) * 2,
        foot_links=("left_wheel_link", "right_wheel_link"),
        trunk_links=("base_link", "left_hip_link", "right_hip_link"),
        nominal_height=0.75,
        stage_heights=(0.40, 0.60, 0.75),
        success_height=0.65,
        fall_height=0.30,
        total_mass=27.669,
        wheel_radius=0.09,
    )
