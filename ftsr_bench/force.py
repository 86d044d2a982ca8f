"""Assistance laws: FTSR's force guidance (paper Eq. 4) and HoST's force curriculum.

Force guidance (Eq. 4), batched numpy:

    k = max(0, 1 - exp(-mu (h_cmd - h)))           height factor, 0 at or above h_cmd
    s = clip(1 - it / t_tag, 0, 1)                  time factor over training iterations
    F = k s F_max e_z                               world frame, at the base CoM
    T = k s T_max log(R_tag R^T)                    rotation vector, world frame

R_tag is the upright orientation nearest to R (shortest arc taking the body z axis b_z onto
world z), so log(R_tag R^T) = arccos(b_z . e_z) * unit(b_z x e_z): yaw is never assisted;
exactly upside down uses the body y axis as rotation axis.

Costs per step (the constrained-RL signals): C1 = |F| / F_max, C2 = |T| / T_max.

Removed after they were measured not to help (docs/notebook/removed.md): the "lift" form of the
help (reduced gravity), withdrawal by height (s moving h_cmd instead of the size), and the stall
step of the adaptive schedule.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .rotations import body_y_axis, body_z_axis

FORCE_SCHEDULES = ("time", "adaptive")
ADAPT_STATISTICS = ("frac_above_h2", "episode_success", "assisted_frac_above_h2")


@dataclass(frozen=True)
class ForceGuidanceConfig:
    f_max: float = 400.0     # N (~1.47 m g for the wheeled biped)
    mu: float = 8.0          # 1/m, height coefficient
    t_max: float = 10.0      # N m / rad
    t_tag: int = 3000        # iteration at which assistance ends ("time" schedule)
    # "time": s = clip(1 - it / t_tag) (the paper). "adaptive": s is a state lowered by
    # `adapt_step` after each rollout whose smoothed `adapt_statistic` exceeds `adapt_high`,
    # raised by the same step below `adapt_low` (see `AdaptiveScale`).
    schedule: str = "time"
    adapt_step: float = 0.005
    adapt_high: float = 0.5     # a floating policy (assist ~ m g, h ~ h2) scores ~0.7: keep withdrawing
    adapt_low: float = 0.3
    adapt_start: float = 1.0    # initial s (e.g. lower when continuing from an assisted policy)
    # the statistic the band applies to: "frac_above_h2" (actuated env-steps above h2) or
    # "episode_success" (assisted episodes of the rollout that succeeded, by
    # TaskConfig.episode_success: above h_succ at the end, or the evaluation's rule) or
    # "assisted_frac_above_h2" (the first, over the assisted episodes' env-steps only: with assist
    # dropout the unassisted envs, lying, would otherwise hold the statistic down)
    adapt_statistic: str = "frac_above_h2"
    # the most the band may give back (adaptive only; >= 1 = no limit): s is kept at or below
    # the lowest s it has reached plus this. Why: on seed 11 with stage 1's reward from the start
    # the policy rose unaided (58 % at 47 min), then began to lose it at s ~0.16, and the band's
    # answer, help back up to 0.535, let it lean on the help again (docs/notebook/sixty_minute_attempts.md)
    adapt_giveback: float = 1.0

    def __post_init__(self):
        if self.schedule not in FORCE_SCHEDULES:
            raise ValueError(f"ForceGuidanceConfig.schedule {self.schedule!r} is not valid; "
                             f"valid choices: {', '.join(FORCE_SCHEDULES)}")
        if self.adapt_statistic not in ADAPT_STATISTICS:
            raise ValueError(f"ForceGuidanceConfig.adapt_statistic {self.adapt_statistic!r} is not valid; "
                             f"valid choices: {', '.join(ADAPT_STATISTICS)}")
        if not 0 <= self.adapt_start <= 1:
            raise ValueError(f"ForceGuidanceConfig.adapt_start = {self.adapt_start} must be in [0, 1]")
        if not (0 < self.adapt_step <= 1 and 0 <= self.adapt_low <= self.adapt_high <= 1):
            raise ValueError(f"ForceGuidanceConfig adapt_step {self.adapt_step} must be in (0, 1] and "
                             f"0 <= adapt_low {self.adapt_low} <= adapt_high {self.adapt_high} <= 1")
        if not 0 <= self.adapt_giveback <= 1:
            raise ValueError(f"ForceGuidanceConfig.adapt_giveback = {self.adapt_giveback} must be in 0..1 "
                             f"(0 = s never rises, 1 = no limit)")
        if self.adapt_giveback < 1 and self.schedule != "adaptive":
            raise ValueError(f"ForceGuidanceConfig.adapt_giveback = {self.adapt_giveback} needs schedule "
                             f"'adaptive', not {self.schedule!r}")
        for name in ("f_max", "mu", "t_max"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"ForceGuidanceConfig.{name} = {getattr(self, name)} must be >= 0")
        if self.t_tag < 1:
            raise ValueError(f"ForceGuidanceConfig.t_tag = {self.t_tag} must be >= 1")


def time_factor(iteration, t_tag):
    return float(np.clip(1.0 - iteration / t_tag, 0.0, 1.0))


def height_factor(height, h_cmd, mu):
    return np.maximum(0.0, 1.0 - np.exp(-mu * (np.asarray(h_cmd) - np.asarray(height))))


def upright_rotation_vector(quat):
    """log(R_tag R^T): angle * axis taking the body z axis onto world z, (N, 3)."""
    bz = body_z_axis(quat)
    cos = np.clip(bz[:, 2], -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.cross(bz, np.array([0.0, 0.0, 1.0]))
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    flip = norm[:, 0] < 1e-9
    axis = np.where(norm > 1e-9, axis / np.maximum(norm, 1e-12), 0.0)
    if np.any(flip):
        upside = flip & (cos < 0)       # exactly upside down: rotate about the body y axis
        axis[upside] = body_y_axis(quat[upside])
    return angle[:, None] * axis


class AdaptiveScale:
    """The "adaptive" time factor: withdraw assistance only as fast as the policy keeps up.

    With the paper's fixed decay every run here floated on the assist and then collapsed
    (fraction above h2 from ~0.5 to 0) while s fell from 0.4 to 0.25: assistance was withdrawn
    faster than the policy adapted (docs/reference.md's prototype saw the same). This rule holds s
    where the policy still succeeds and lowers it only after it does.

    With `cfg.adapt_giveback` < 1, s is also kept at or below `lowest` (the lowest s set so
    far) + adapt_giveback: the band may give some help back, not all of it."""

    def __init__(self, cfg: ForceGuidanceConfig, smoothing: float = 0.3):
        self.cfg, self.smoothing = cfg, smoothing
        self.scale, self.ema = cfg.adapt_start, None
        self.lowest = cfg.adapt_start

    def update(self, statistic: float, weight: float = 1.0) -> float:
        """statistic: this rollout's value of `cfg.adapt_statistic` (a fraction in [0, 1]);
        weight scales the smoothing (a per-pose schedule passes its pose's share of the
        rollout's episodes, so its average spans as many episodes as the one schedule's)."""
        # plain floats: a numpy scalar here (a per-pose share count / total) would reach the
        # checkpoint, which torch.load(weights_only=True) then refuses to read
        x, weight = float(statistic), float(weight)
        self.ema = x if self.ema is None else self.ema + self.smoothing * weight * (x - self.ema)
        if self.ema > self.cfg.adapt_high:
            self.scale = max(0.0, self.scale - self.cfg.adapt_step)
        elif self.ema < self.cfg.adapt_low:
            self.scale = min(1.0, self.lowest + self.cfg.adapt_giveback, self.scale + self.cfg.adapt_step)
        self.lowest = min(self.lowest, self.scale)
        return self.scale

    def state_dict(self):
        return {"scale": self.scale, "ema": self.ema, "lowest": self.lowest}

    def load_state_dict(self, d):
        self.scale, self.ema = float(d["scale"]), (None if d["ema"] is None else float(d["ema"]))
        # checkpoints from before the give-back cap: the lowest s is not known, the saved s stands in
        self.lowest = float(d.get("lowest", self.scale))


def assist_wrench(height, h_cmd, quat, iteration, cfg: ForceGuidanceConfig, scale=None):
    """Eq. 4. height, h_cmd (N,); quat (N, 4) (w, x, y, z). Returns (force, torque), (N, 3) each.
    `scale` replaces the time factor s when given (the adaptive schedule): a number, or one
    per env (N,) (the assist spread)."""
    height = np.asarray(height, dtype=np.float64)
    h_cmd, quat = np.asarray(h_cmd, dtype=np.float64), np.asarray(quat, dtype=np.float64)
    n = len(height) if height.ndim == 1 else -1
    if n < 0 or h_cmd.shape != (n,) or quat.shape != (n, 4):
        raise ValueError(f"assist_wrench shapes height {height.shape}, h_cmd {h_cmd.shape}, quat {quat.shape}; "
                         "valid: (N,), (N,), (N, 4)")
    s = time_factor(iteration, cfg.t_tag) if scale is None else np.asarray(scale, dtype=np.float64)
    if np.ndim(s) not in (0, 1) or (np.ndim(s) == 1 and np.shape(s) != (n,)):
        raise ValueError(f"assist_wrench scale shape {np.shape(s)}; valid: a number or ({n},)")
    gain = height_factor(height, h_cmd, cfg.mu) * s
    force = np.zeros((len(height), 3))
    force[:, 2] = gain * cfg.f_max
    torque = (gain * cfg.t_max)[:, None] * upright_rotation_vector(quat)
    return force, torque


def assist_costs(force, torque, cfg: ForceGuidanceConfig):
    """C1 = |F| / F_max, C2 = |T| / T_max, (N, 2)."""
    c1 = np.linalg.norm(force, axis=-1) / max(cfg.f_max, 1e-9)
    c2 = np.linalg.norm(torque, axis=-1) / max(cfg.t_max, 1e-9)
    return np.stack([c1, c2], -1)


@dataclass(frozen=True)
class ForceCurriculumConfig:
    """HoST's force curriculum (docs/reference.md): an upward force while nearly upright, each
    env's own, decreased at that env's resets when the envs resetting with it stood up on
    average."""
    f_start: float = 163.0        # N (HoST: 200 N on a 35 kg G1, ~0.6 m g; here 0.6 m g)
    f_step: float = 20.0          # N removed per decay event
    upright_gz: float = -0.8      # applied only while projected gravity z < this
    success_height: float = 0.65  # m, mean final height of the resetting envs that triggers decay
    rescale_start: float = 1.0    # HoST's action rescaler beta
    rescale_step: float = 0.02
    rescale_min: float = 0.25


class ForceCurriculum:
    """HoST's curriculum as its public code keeps it (`update_force_curriculum(env_ids)`): the
    force and the action rescaler are per-env buffers, and a reset changes only the resetting
    envs' entries, so each env loses help at its own resets. (A single shared force lowered at
    every batch of resets lost it at nearly every step once the resets were staggered.) Its
    state is checkpointed by the learner."""

    def __init__(self, cfg: ForceCurriculumConfig, num_envs: int):
        self.cfg = cfg
        self.force = np.full(num_envs, cfg.f_start)
        self.rescale = np.full(num_envs, cfg.rescale_start)

    def wrench(self, proj_gravity_z):
        n = len(proj_gravity_z)
        f = np.zeros((n, 3))
        f[:, 2] = np.where(np.asarray(proj_gravity_z) < self.cfg.upright_gz, self.force, 0.0)
        return f, np.zeros((n, 3))

    def on_reset(self, ids, final_heights):
        """Envs `ids` end their episodes at `final_heights`: if those stood up on average, their
        own force and rescaler step down."""
        if len(ids) and float(np.mean(final_heights)) > self.cfg.success_height:
            self.force[ids] = np.maximum(0.0, self.force[ids] - self.cfg.f_step)
            self.rescale[ids] = np.maximum(self.cfg.rescale_min, self.rescale[ids] - self.cfg.rescale_step)

    def state_dict(self):
        return {"force": self.force.tolist(), "rescale": self.rescale.tolist()}

    def load_state_dict(self, d):
        # a checkpoint from before the per-env buffers holds one number: every env starts there
        self.force[:] = np.asarray(d["force"], dtype=np.float64)
        self.rescale[:] = np.asarray(d["rescale"], dtype=np.float64)
