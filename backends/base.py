"""The backend protocol: what every simulator module provides (batch-first numpy, float64,
world frame z-up, quaternions (w, x, y, z))."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PHYSICS_DT = 0.005  # s, 200 Hz

# Parameters `randomize` accepts: name -> per-env shape suffix.
RANDOMIZABLE = {
    "friction": (),          # ground friction coefficient of the robot's contacts
    "restitution": (),       # coefficient of restitution of the robot's contacts
    "base_mass_offset": (),  # kg added to the base link
    "base_com_offset": (3,), # m added to the base link's centre of mass (base frame)
    "kp_scale": (),          # multiplies kp of every leg joint
    "kd_scale": (),          # multiplies kd of every joint
    "motor_strength": (),    # multiplies every motor torque before the torque-speed clip
    "velocity_limit_scale": (),  # multiplies every motor's no-load speed (where the torque-speed
                                 # line reaches zero torque); 1 = the robot's motors
}


@dataclass
class RobotState:
    base_pos: np.ndarray       # (N, 3) m, world
    base_quat: np.ndarray      # (N, 4) (w, x, y, z), body -> world
    base_lin_vel: np.ndarray   # (N, 3) m/s, world
    base_ang_vel: np.ndarray   # (N, 3) rad/s, body frame
    joint_pos: np.ndarray      # (N, J) rad, spec order
    joint_vel: np.ndarray      # (N, J) rad/s
    joint_torque: np.ndarray   # (N, J) N m, applied on the last substep
    contact_forces: np.ndarray  # (N, n_foot_links, 3) N, world, force of the ground on the link
    trunk_contact: np.ndarray  # (N,) bool, a trunk link touches the ground
    foot_pos: np.ndarray = field(default=None)  # (N, n_foot_links, 3) m, world
    sim_failed: np.ndarray = field(default=None)  # (N,) bool: the engine reset this env on the last
                                                  # step (numerical blow-up); its state is meaningless


def check_finite_rows(name, arr, valid="finite numbers"):
    """Raise a ValueError naming the first envs (rows of arr) that hold a NaN or an infinity."""
    bad = ~np.isfinite(arr)
    if bad.any():
        rows = np.unique(np.nonzero(bad)[0])[:8].tolist()
        raise ValueError(f"{name} of env(s) {rows} are not finite; valid: {valid}")


def check_reset_args(n, spec, env_ids, base_pos, base_quat, joint_pos, base_lin_vel=None, base_ang_vel=None,
                     joint_vel=None):
    """Validated `reset` arguments: env_ids distinct in [0, n); one row per id of each state array,
    finite; base quaternions of unit norm (to 1e-3). A row count that numpy would broadcast
    (one pose for several ids) is refused: it was accepted by one backend and not the other."""
    ids = np.asarray(env_ids)
    if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
        raise ValueError(f"env_ids must be a 1-D array of integers, got shape {ids.shape} of {ids.dtype}")
    ids = ids.astype(np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= n):
        raise ValueError(f"env_ids must be in [0, {n}), got {ids.min()} .. {ids.max()}")
    if len(np.unique(ids)) != len(ids):
        raise ValueError("env_ids must be distinct; valid: each env once per reset")
    k, j = len(ids), spec.num_joints
    out = []
    for name, arr, cols in (("base_pos", base_pos, 3), ("base_quat", base_quat, 4), ("joint_pos", joint_pos, j),
                            ("base_lin_vel", base_lin_vel, 3), ("base_ang_vel", base_ang_vel, 3),
                            ("joint_vel", joint_vel, j)):
        if arr is None:
            if name in ("base_pos", "base_quat", "joint_pos"):
                raise ValueError(f"{name} is required")
            out.append(None)
            continue
        a = np.asarray(arr, dtype=np.float64)
        if a.shape != (k, cols):
            raise ValueError(f"{name} shape {a.shape}, expected {(k, cols)} (one row per env id)")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} is not finite; valid: finite numbers")
        out.append(a)
    norm = np.linalg.norm(out[1], axis=1)
    if k and np.abs(norm - 1).max() > 1e-3:
        raise ValueError(f"base_quat norms {norm.min():.4g} .. {norm.max():.4g}; valid: unit quaternions "
                         "(w, x, y, z)")
    return (ids, *out)


def check_step_args(n, spec, joint_targets, wheel_velocity_targets, wrench):
    """Validated float64 arrays of `step`'s arguments."""
    j, w = spec.num_joints, len(spec.wheel_joints)
    jt = np.asarray(joint_targets, dtype=np.float64)
    wv = np.asarray(wheel_velocity_targets, dtype=np.float64)
    if jt.shape != (n, j):
        raise ValueError(f"joint_targets shape {jt.shape}, expected {(n, j)}")
    if wv.shape != (n, w):
        raise ValueError(f"wheel_velocity_targets shape {wv.shape}, expected {(n, w)}")
    check_finite_rows("joint_targets", jt)   # a NaN target would be simulated, and the state with it
    check_finite_rows("wheel_velocity_targets", wv)
    if wrench is not None:
        f, t = (np.asarray(a, dtype=np.float64) for a in wrench)
        if f.shape != (n, 3) or t.shape != (n, 3):
            raise ValueError(f"wrench arrays must be {(n, 3)}, got {f.shape} and {t.shape}")
        if not (np.isfinite(f).all() and np.isfinite(t).all()):
            raise ValueError("wrench arrays are not finite; valid: finite forces (N) and torques (N m)")
        wrench = (f, t)
    return jt, wv, wrench


def restitution_to_dampratio(e):
    """MuJoCo has no restitution coefficient; bounciness comes from the contact damping
    ratio. A linear spring-damper rebounding with restitution e has
    zeta = -ln e / sqrt(pi^2 + ln^2 e), i.e. zeta < 0.36 over the paper's range e in
    [0.3, 1], and such weakly damped soft contacts went unstable at dt = 0.005 (robots
    tunnelling into the heightfield). So e in [0.3, 1] maps monotonically onto
    zeta in [1.0, 0.5]: higher restitution, bouncier contact, stable integration."""
    e = np.clip(np.asarray(e, dtype=np.float64), 0.3, 1.0)
    return 1.0 - 0.5 * (e - 0.3) / 0.7


class Actuators:
    """Per-env gains and motor parameters, shared bookkeeping of both backends."""

    def __init__(self, spec, num_envs):
        self.spec = spec
        n = num_envs
        self.kp0, self.kd0 = spec.arr("kp"), spec.arr("kd")
        self.kp = np.tile(self.kp0, (n, 1))
        self.kd = np.tile(self.kd0, (n, 1))
        self.strength = np.ones((n, 1))
        self.effort = spec.arr("effort_limit")
        self.vmax0 = spec.arr("velocity_limit")
        self.vmax = np.tile(self.vmax0, (n, 1))
        self.wheel_mask = spec.wheel_mask
        self.q_target = np.tile(spec.arr("default_joint_pos"), (n, 1))
        self.v_target = np.zeros((n, spec.num_joints))
        self.torque = np.zeros((n, spec.num_joints))

    def set_targets(self, joint_targets, wheel_velocity_targets):
        self.q_target[:] = joint_targets
        self.v_target[:] = 0.0
        self.v_target[:, self.spec.wheel_idx] = wheel_velocity_targets

    def randomize(self, ids, params):
        if "kp_scale" in params:
            self.kp[ids] = self.kp0 * np.asarray(params["kp_scale"])[:, None]
        if "kd_scale" in params:
            self.kd[ids] = self.kd0 * np.asarray(params["kd_scale"])[:, None]
        if "motor_strength" in params:
            self.strength[ids, 0] = params["motor_strength"]
        if "velocity_limit_scale" in params:
            self.vmax[ids] = self.vmax0 * np.asarray(params["velocity_limit_scale"])[:, None]


def check_params(params, n_ids):
    for k, v in params.items():
        if k not in RANDOMIZABLE:
            raise ValueError(f"unknown randomization parameter {k!r}; valid choices: {', '.join(RANDOMIZABLE)}")
        shape = (n_ids,) + RANDOMIZABLE[k]
        if np.shape(v) != shape:
            raise ValueError(f"randomization {k!r} has shape {np.shape(v)}, expected {shape}")
