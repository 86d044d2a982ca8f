"""`RobotSpec`: everything both simulators and the task need to know about a robot.

A spec is a frozen, validated description: the URDF file both backends load, the actuated
joints in one fixed order (the order of every joint array in the project), PD gains, the
motor model's limits, action scales, contact links and the task's heights.
"""
from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class RobotSpec:
    name: str
    urdf_path: str
    base_link: str
    joint_names: tuple[str, ...]          # actuated joints, the project's joint order
    wheel_joints: tuple[str, ...]         # subset of joint_names driven by velocity
    default_joint_pos: tuple[float, ...]  # rad, standing pose (wheels 0)
    kp: tuple[float, ...]                 # N m / rad (0 for wheels)
    kd: tuple[float, ...]                 # N m s / rad (wheels: velocity gain kd_w)
    effort_limit: tuple[float, ...]       # N m, stall torque of the motor model
    velocity_limit: tuple[float, ...]     # rad/s, no-load speed of the motor model
    action_scale: tuple[float, ...]       # rad per unit action (legs), rad/s (wheels)
    armature: tuple[float, ...]           # kg m^2, reflected rotor inertia
    damping: tuple[float, ...]            # N m s / rad, passive joint damping
    foot_links: tuple[str, ...]           # wheels or feet: contact forces are reported
    trunk_links: tuple[str, ...]          # ground contact on these means "lying"
    nominal_height: float                 # m, base height standing
    stage_heights: tuple[float, float, float]  # h1, h2, h3 (m)
    success_height: float                 # m, h_succ of the evaluation
    fall_height: float = 0.30             # m, h_fall of the evaluation
    total_mass: float = 0.0               # kg, informative (tests check it)
    wheel_radius: float = 0.0             # m, 0 for robots without wheels
    lying_height_max: float = 0.3         # m, a robot lying down rests below this
    locked_joints: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        n = len(self.joint_names)
        for f in ("default_joint_pos", "kp", "kd", "effort_limit", "velocity_limit",
                  "action_scale", "armature", "damping"):
            if len(getattr(self, f)) != n:
                raise ValueError(f"RobotSpec {self.name}: {f} has {len(getattr(self, f))} "
                                 f"entries, expected {n} (one per joint)")
        unknown = set(self.wheel_joints) - set(self.joint_names)
        if unknown:
            raise ValueError(f"RobotSpec {self.name}: wheel joints {sorted(unknown)} not in joint_names")
        h1, h2, h3 = self.stage_heights
        if not 0 < h1 < h2 <= h3:
            raise ValueError(f"RobotSpec {self.name}: stage heights must increase, got {self.stage_heights}")

    # Derived index helpers (numpy, cheap to recompute).
    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def wheel_mask(self) -> np.ndarray:
        return np.array([j in self.wheel_joints for j in self.joint_names])

    @property
    def wheel_idx(self) -> np.ndarray:
        return np.flatnonzero(self.wheel_mask)

    @property
    def leg_idx(self) -> np.ndarray:
        return np.flatnonzero(~self.wheel_mask)

    def arr(self, name: str) -> np.ndarray:
        return np.asarray(getattr(self, name), dtype=np.float64)


@functools.lru_cache(maxsize=None)
def _urdf_joint_texts(urdf_path: str, joint_names: tuple[str, ...]) -> dict:
    """Each joint's `<joint>` element text in the URDF ("" when absent), read once per file."""
    text = Path(urdf_path).read_text()
    found = {j: re.search(rf'<joint name="{j}"[^>]*>.*?</joint>', text, re.S) for j in joint_names}
    return {j: m.group(0) if m else "" for j, m in found.items()}


def urdf_joint_limits(spec: RobotSpec) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) position limits (rad) of the spec's joints from its URDF, +-inf where none."""
    texts = _urdf_joint_texts(spec.urdf_path, spec.joint_names)
    lo, hi = np.full(spec.num_joints, -np.inf), np.full(spec.num_joints, np.inf)
    for i, j in enumerate(spec.joint_names):
        lim = re.search(r'lower="([^"]+)" upper="([^"]+)"', texts[j])
        if lim:
            lo[i], hi[i] = float(lim.group(1)), float(lim.group(2))
    return lo, hi


def urdf_roll_axis_joints(spec: RobotSpec) -> tuple[str, ...]:
    """Joints whose axis (from the URDF) is not along y: their angle changes sign in a mirror."""
    texts = _urdf_joint_texts(spec.urdf_path, spec.joint_names)
    out = []
    for j in spec.joint_names:
        ax = re.search(r'<axis xyz="([^"]+)"', texts[j])
        axis = np.array([float(v) for v in ax.group(1).split()]) if ax else np.array([1.0, 0.0, 0.0])
        if abs(axis[1]) < 0.5:
            out.append(j)
    return tuple(out)
