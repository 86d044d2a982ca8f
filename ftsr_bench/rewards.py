"""Height-progressive stage-wise rewards (paper Table II) and the `StageSchedule`.

Every term is a function of a `RewardInputs` batch returning (N,) raw values; its weight
depends on the stage p (0 = upper-body erection r^u, 1 = standing-up r^s, 2 = walking r^w);
`None` marks a term inactive in that stage. The reward of a step is
sum_i w_i(p) * term_i * dt (dt = 0.02 s policy step). Kernels are exp(-8.3 err^2).

| term           | definition                                        | r^u     | r^s     | r^w     |
|----------------|---------------------------------------------------|---------|---------|---------|
| lin_vel        | exp(-8.3 |v_xy - v_xy^cmd|^2), body-yaw frame, m/s | -       | -       | 7.0     |
| ang_vel        | exp(-8.3 (w_z - w_z^cmd)^2), rad/s                | -       | -       | 4.0     |
| orientation    | |g_xy| of the projected gravity                    | -2.6    | -2.8    | -10.0   |
| torques        | |tau|^2, N^2 m^2                                  | -1e-6   | -1e-6   | -1e-6   |
| dof_acc        | |qddot|^2, (rad/s^2)^2                            | -2.5e-8 | -2.5e-6 | -2.5e-6 |
| dof_vel        | |qdot|^2, (rad/s)^2                               | -       | -       | -0.01   |
| action_rate    | |a_t - a_{t-1}|^2                                 | -0.06   | -0.02   | -0.08   |
| action_smooth  | |a_t - 2 a_{t-1} + a_{t-2}|^2                     | -       | -       | -0.04   |
| dof_pos        | |q_leg - q_nominal|^2, rad^2                       | -0.06   | -0.1    | -0.12   |
| dof_energy     | |qdot * tau|^2, W^2                               | -       | -       | -1e-4   |
| base_height    | exp(-8.3 (h - h_cmd_p)^2), m                      | 4.0     | 6.0     | 5.0     |
| termination    | 1 if the episode ended lying idle (n_te)          | -200    | -100    | -500    |
| feet_distance  | ||p_y^lw - p_y^rw| - 0.35|, body frame, m        | -       | -       | -2.0    |
| leg_bias       | |q_left - mirror(q_right)|, rad                   | -2.0    | -0.02   | -       |
| no_fly         | 1 if both wheels/feet off the ground (n_nf)       | -2.0    | -       | -0.2    |
| wheel_force    | exp(-8.3 ((sum f_z - M g) / (M g))^2)             | 4.0     | -       | -       |

Terms outside Table II, off unless a `TaskConfig.reward_weights` row weighs them:

| term           | definition                                        | why                          |
|----------------|---------------------------------------------------|------------------------------|
| height_floor   | exp(-8.3 (min(h, h1) - h1)^2), h1 = stage 0's     | stage 0's pull off the ground |
|                | target (StageSchedule.heights[0]), m; 1 above h1  | without holding the base at h1 |
| orientation_at_height | 1 - (1 - |g_xy|) exp(-8.3 (h - h_cmd_p)^2):  | orientation's credit for being |
|                | |g_xy| at the stage's target height, 1 (no credit) | upright only as far as the base |
|                | with the base far below it                         | is up: no reward for sitting   |

Reading notes (where Table II is ambiguous, the choice made here):
- `wheel_force` has a positive weight and the text says it *rewards* wheel force approaching
  the weight, so it is the project's usual kernel of the relative error, not a raw square.
- `dof_pos` and `leg_bias` use leg joints only (wheel angles are unbounded); `leg_bias`
  mirrors the hip roll sign so a symmetric pose scores 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

KERNEL = 8.3
FEET_DISTANCE_TARGET = 0.35


@dataclass
class RewardInputs:
    lin_vel_body: np.ndarray    # (N, 3) m/s, base frame
    ang_vel_body: np.ndarray    # (N, 3) rad/s
    commands: np.ndarray        # (N, 3) vx, vy, yaw rate
    proj_gravity: np.ndarray    # (N, 3)
    torque: np.ndarray          # (N, J)
    joint_acc: np.ndarray       # (N, J)
    joint_vel: np.ndarray       # (N, J)
    joint_pos_leg_err: np.ndarray  # (N, L) q - q_nominal, legs
    action: np.ndarray          # (N, J)
    last_action: np.ndarray
    last_last_action: np.ndarray
    height: np.ndarray          # (N,) m above ground
    h_cmd: np.ndarray           # (N,) stage target height
    h_floor: np.ndarray         # (N,) stage 0's target height h1 (the height_floor term)
    terminated: np.ndarray      # (N,) bool, lying-idle termination
    feet_y_body: np.ndarray     # (N, 2) left, right foot y in base frame
    leg_left: np.ndarray        # (N, L/2) left leg joints
    leg_right_mirrored: np.ndarray
    feet_contact: np.ndarray    # (N, n_feet) bool
    feet_force_z: np.ndarray    # (N,) N, sum over feet
    weight: float               # N, M g


def _kernel(err2):
    return np.exp(-KERNEL * err2)


TERMS: dict[str, Callable[[RewardInputs], np.ndarray]] = {
    "lin_vel": lambda x: _kernel(np.sum((x.lin_vel_body[:, :2] - x.commands[:, :2]) ** 2, -1)),
    "ang_vel": lambda x: _kernel((x.ang_vel_body[:, 2] - x.commands[:, 2]) ** 2),
    "orientation": lambda x: np.linalg.norm(x.proj_gravity[:, :2], axis=-1),
    "torques": lambda x: np.sum(x.torque ** 2, -1),
    "dof_acc": lambda x: np.sum(x.joint_acc ** 2, -1),
    "dof_vel": lambda x: np.sum(x.joint_vel ** 2, -1),
    "action_rate": lambda x: np.sum((x.action - x.last_action) ** 2, -1),
    "action_smooth": lambda x: np.sum((x.action - 2 * x.last_action + x.last_last_action) ** 2, -1),
    "dof_pos": lambda x: np.sum(x.joint_pos_leg_err ** 2, -1),
    "dof_energy": lambda x: np.sum((x.joint_vel * x.torque) ** 2, -1),
    "base_height": lambda x: _kernel((x.height - x.h_cmd) ** 2),
    "termination": lambda x: x.terminated.astype(np.float64),
    "feet_distance": lambda x: np.abs(np.abs(x.feet_y_body[:, 0] - x.feet_y_body[:, 1]) - FEET_DISTANCE_TARGET),
    "leg_bias": lambda x: np.linalg.norm(x.leg_left - x.leg_right_mirrored, axis=-1),
    "no_fly": lambda x: (~np.any(x.feet_contact, -1)).astype(np.float64),
    "wheel_force": lambda x: _kernel(((x.feet_force_z - x.weight) / x.weight) ** 2),
    # Stage 1's kernel around 0.60-0.70 m is nearly flat at a lying base (0.08 at 0.15 m for a
    # 0.70 m target, slope 0.7 per m; stage 0's 0.40 m target: 0.59, slope 2.5 per m); every
    # stage-0 run learned the front push-up first, and no stage-1 run but a kneeling one learned
    # it. This term keeps stage 0's pull from the ground and saturates above h1, so it never
    # holds the stand down.
    "height_floor": lambda x: _kernel((np.minimum(x.height, x.h_floor) - x.h_floor) ** 2),
}
# Orientation weighed by the base_height kernel. Table II's |g_xy| pays in full for an upright
# trunk at any height: stage 1's policies that never rose from the front sit upright on the
# ground (tilt 0-5 deg at 0.15 m, hips flexed ~100 deg, legs out in front) for the whole
# episode, a gain of 2.7 per step over lying, a third of the stand's 8.2. This term gives the same
# credit at the target height and none on the ground; below the target it only falls as the
# base rises, so no rise costs more than lying.
TERMS["orientation_at_height"] = lambda x: 1.0 - (1.0 - TERMS["orientation"](x)) * TERMS["base_height"](x)
# terms outside Table II: off unless a reward_weights row weighs them
EXTRA_TERMS = ("height_floor", "orientation_at_height")

# Table II weights per stage (r^u, r^s, r^w); None = inactive.
TABLE_II: dict[str, tuple] = {
    "lin_vel": (None, None, 7.0),
    "ang_vel": (None, None, 4.0),
    "orientation": (-2.6, -2.8, -10.0),
    "torques": (-1e-6, -1e-6, -1e-6),
    "dof_acc": (-2.5e-8, -2.5e-6, -2.5e-6),
    "dof_vel": (None, None, -0.01),
    "action_rate": (-0.06, -0.02, -0.08),
    "action_smooth": (None, None, -0.04),
    "dof_pos": (-0.06, -0.1, -0.12),
    "dof_energy": (None, None, -1e-4),
    "base_height": (4.0, 6.0, 5.0),
    "termination": (-200.0, -100.0, -500.0),
    "feet_distance": (None, None, -2.0),
    "leg_bias": (-2.0, -0.02, None),
    "no_fly": (-2.0, None, -0.2),
    "wheel_force": (4.0, None, None),
}

# HoST's reward groups (the multi-critic `host` method), mapped onto this task's terms. HoST
# (legged_gym g1 configs: reward_groups task / regu / style / target, weights 2.5 / 0.1 / 1 / 1)
# puts the uprightness and height terms in "task", the effort terms in "regu", the posture terms
# in "style" and the terms of holding the stand once up in "target" (post-task); here the last
# are Table II's stage-2 velocity terms. Every Table II term is in exactly one group.
REWARD_GROUPS = {
    "task": ("base_height", "orientation", "termination", "wheel_force", "height_floor", "orientation_at_height"),
    "regularization": ("torques", "dof_acc", "dof_vel", "action_rate", "action_smooth", "dof_energy"),
    "style": ("dof_pos", "leg_bias", "feet_distance", "no_fly"),
    "post_task": ("lin_vel", "ang_vel"),
}


class RewardTable:
    """Explicitly registered terms with per-stage weights, and optionally per fallen pose:
    `pose_masks` maps a term to a boolean array over pose indices (False = off in the episodes
    from that pose, TaskConfig.reward_poses)."""

    def __init__(self, weights: dict[str, tuple] | None = None, dt: float = 0.02,
                 pose_masks: dict[str, np.ndarray] | None = None):
        weights = dict(TABLE_II if weights is None else weights)
        unknown = set(weights) - set(TERMS)
        if unknown:
            raise ValueError(f"unknown reward terms {sorted(unknown)}; valid choices: {', '.join(TERMS)}")
        self.names = tuple(weights)
        self.dt = dt
        self.w = np.array([[np.nan if v is None else v for v in weights[n]] for n in self.names])
        self.pose_masks = {k: np.asarray(v, dtype=bool) for k, v in (pose_masks or {}).items()}

    def compute(self, x: RewardInputs, stage: np.ndarray,
                pose: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Total reward (N,) and each weighted term (N,) for stages (N,) int and, where a term
        has a pose mask, the episodes' fallen poses (N,) int."""
        if self.pose_masks and pose is None:   # a mask indexed by None would broadcast to a wrong shape
            raise ValueError(f"pose masks for {', '.join(self.pose_masks)} need the episodes' poses")
        terms = {}
        total = np.zeros(len(x.height))
        for i, name in enumerate(self.names):
            w = self.w[i][stage]
            if name in self.pose_masks:
                w = np.where(self.pose_masks[name][pose], w, np.nan)
            active = ~np.isnan(w)
            if not np.any(active):
                terms[name] = np.zeros_like(total)
                continue
            val = np.where(active, np.nan_to_num(w) * TERMS[name](x) * self.dt, 0.0)
            terms[name] = val
            total += val
        return total, terms


class StageSchedule:
    """The 2/3 rule over rollout statistics (paper Sec. II-D), monotone by default.

    After each rollout: frac1 = fraction of env-steps with h > h1, frac2 with h > h2.
    0 -> 1 when frac1 > 2/3 (and the mean assist force is below `force_gate_stage1`, default
    off); 1 -> 2 when frac2 > 2/3 and the rollout's mean assist force is below `force_gate` (N). The force law's h_cmd is the current stage's target height."""

    def __init__(self, heights, force_gate: float, fraction: float = 2 / 3,
                 allow_regression: bool = False, single_stage: int | None = None, smoothing: float = 0.1,
                 force_gate_stage1: float = float("inf")):
        self.heights = tuple(heights)
        # With the assist floating the robot near h_cmd, the height-only 0 -> 1 rule passes as
        # soon as training starts and r^u (whose wheel-force term teaches the wheels to carry
        # the weight) is never trained; an optional force gate keeps stage 0 until the robot
        # carries part of its weight.
        self.force_gate_stage1 = force_gate_stage1
        # The rollout statistics are smoothed (EMA, ~10 rollouts): all envs start lying at the
        # same time, and the assist launches them in phase, so one rollout caught at the top
        # of that synchronized bounce passed every gate within 4 iterations.
        self.smoothing = smoothing
        self.ema = None
        self.force_gate, self.fraction = force_gate, fraction
        self.allow_regression = allow_regression
        self.single_stage = single_stage    # `no_swr`: one stage (r^w) throughout
        self.stage = 2 if single_stage is not None else 0
        if single_stage is not None:
            self.stage = single_stage

    @property
    def h_cmd(self) -> float:
        return self.heights[self.stage]

    def update(self, frac1: float, frac2: float, mean_force: float) -> int:
        if self.single_stage is not None:
            return self.stage
        x = np.array([frac1, frac2, mean_force], dtype=np.float64)
        if self.ema is None:
            self.ema = np.array([0.0, 0.0, x[2]])
        self.ema += self.smoothing * (x - self.ema)
        frac1, frac2, mean_force = self.ema
        want = 0
        if frac1 > self.fraction and mean_force < self.force_gate_stage1:
            want = 1
            if frac2 > self.fraction and mean_force < self.force_gate:
                want = 2
        if want > self.stage:
            self.stage = self.stage + 1       # one stage at a time
        elif want < self.stage and self.allow_regression:
            self.stage = want
        return self.stage

    def state_dict(self):
        return {"stage": self.stage, "ema": None if self.ema is None else [float(v) for v in self.ema]}

    def load_state_dict(self, d):
        self.stage = int(d["stage"])
        self.ema = None if d.get("ema") is None else np.array(d["ema"], dtype=np.float64)
