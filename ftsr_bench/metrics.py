"""Evaluation metrics, accumulated per environment over one episode (numpy).

| metric   | definition                                                                     |
|----------|--------------------------------------------------------------------------------|
| success  | base height rose above h_succ and never dropped below h_fall afterwards        |
| E_feet   | sum over wheels/feet of squared displacement (cm^2) per step after standing,   |
|          | divided by (standing steps + 1) (HoST's definition)                             |
| E_smth   | mean over actuated steps of sum_j (q_t - 2 q_{t-1} + q_{t-2})^2 * 180/pi,       |
|          | leg joints (HoST's: all of the G1's joints)                                     |
| E_engy   | sum over the steps before standing of sum_j |qdot_j| |tau_j| * dt (J): a sum    |
|          | per episode, as HoST's evaluation code computes it (not a mean per step)        |

HoST's evaluation code (OpenRobotLab/HoST, `scripts/eval/eval_ground.py`) also averages the
three motion metrics over every episode, a failed one counting 0 for E_feet; here they are
means over the successful episodes, and None without one, as the FTSR paper's table prints "/"
for its 0 % rows.

Besides the success rate, `summarize` splits the failures (why: a policy that rises and then
drops its stand reads like one that never rose, and the two need different fixes):
| key                    | definition                                                          |
|------------------------|---------------------------------------------------------------------|
| rose_rate              | % of episodes whose base rose above h_succ at some step             |
| fell_after_rising_rate | % of episodes that rose and later dropped below h_fall (failures)   |
| fall_time_s            | median time from the episode's start (s) of that first drop; None   |
|                        | when no episode fell after rising                                   |
| near_miss_rate         | % of episodes that never rose above h_succ but peaked within        |
|                        | NEAR_MISS_M (5 cm) under it (a stand in a crouch under the rule     |
|                        | fails it in every episode whose rise does not overshoot)            |
"""
from __future__ import annotations

import numpy as np


def track_success(rose, fell_after, height, h_succ, h_fall):
    """One step of the success rule, in place on per-env bools: a fall below h_fall counts only
    after a step that began above h_succ; success = rose & ~fell_after. The one definition of
    the rule, shared by the evaluation (EpisodeMetrics) and training (TaskConfig.episode_success).
    Returns the envs whose fall after rising is counted at this step (their first)."""
    first_drop = rose & (height < h_fall) & ~fell_after
    fell_after |= first_drop
    rose |= height > h_succ
    return first_drop


NEAR_MISS_M = 0.05   # m under h_succ: the band of `near_miss_rate`


class EpisodeMetrics:
    def __init__(self, num_envs, leg_idx, h_succ, h_fall, dt=0.02, unactuated_steps=30):
        n = num_envs
        self.leg_idx, self.h_succ, self.h_fall, self.dt = leg_idx, h_succ, h_fall, dt
        self.unactuated = unactuated_steps
        self.stood = np.zeros(n, bool)
        self.fell_after = np.zeros(n, bool)
        self.fall_step = np.full(n, -1, np.int64)   # the step of the first drop after rising
        self.peak = np.full(n, -np.inf)             # the base's highest point so far (m)
        self.t = np.zeros(n, np.int64)
        self.feet_sum = np.zeros(n)
        self.stand_steps = np.zeros(n)
        self.smth_sum = np.zeros(n)
        self.smth_steps = np.zeros(n)
        self.engy_sum = np.zeros(n)
        self.pre_steps = np.zeros(n)
        self.q1 = self.q2 = None
        self.last_feet = None

    def update(self, height, joint_pos, joint_vel, joint_torque, foot_pos):
        """One policy step of every env (call before any reset of that env)."""
        q = joint_pos[:, self.leg_idx]
        self.t += 1
        actuated = self.t > self.unactuated
        if self.q2 is not None:
            d2 = np.sum((q - 2 * self.q1 + self.q2) ** 2, -1) * 180.0 / np.pi
            m = actuated & (self.t > self.unactuated + 2)
            self.smth_sum += np.where(m, d2, 0.0)
            self.smth_steps += m
        self.q2, self.q1 = self.q1, q.copy()
        standing_before = self.stood.copy()
        pre = actuated & ~standing_before
        self.engy_sum += np.where(pre, np.sum(np.abs(joint_vel) * np.abs(joint_torque), -1) * self.dt, 0.0)
        self.pre_steps += pre
        if self.last_feet is not None:
            disp = np.sum(((foot_pos - self.last_feet) * 100.0) ** 2, axis=(-1, -2))
            self.feet_sum += np.where(standing_before, disp, 0.0)
            self.stand_steps += standing_before
        self.last_feet = foot_pos.copy()
        first_drop = track_success(self.stood, self.fell_after, height, self.h_succ, self.h_fall)
        self.fall_step[first_drop] = self.t[first_drop]
        np.maximum(self.peak, height, out=self.peak)

    def result(self):
        succ = self.stood & ~self.fell_after
        return {
            "success": succ,
            "e_feet": self.feet_sum / (self.stand_steps + 1),
            "e_smth": self.smth_sum / np.maximum(self.smth_steps, 1),
            "e_engy": self.engy_sum.copy(),
            "stood": self.stood.copy(),
            "fell_after": self.fell_after.copy(),
            "fall_time_s": np.where(self.fall_step >= 0, self.fall_step * self.dt, np.nan),
            # never above h_succ, but within NEAR_MISS_M under it
            "near_miss": ~self.stood & (self.peak > self.h_succ - NEAR_MISS_M),
        }


def summarize(per_env: dict, ids=None) -> dict:
    """Success rate (%) over all episodes; motion metrics over the successful ones."""
    sel = slice(None) if ids is None else ids
    succ = per_env["success"][sel]
    out = {"success_rate": float(100.0 * succ.mean()) if len(succ) else 0.0, "episodes": int(len(succ))}
    for k in ("e_feet", "e_smth", "e_engy"):
        out[k] = float(per_env[k][sel][succ].mean()) if succ.any() else None
    if "fell_after" in per_env and len(succ):
        fell = per_env["fell_after"][sel]
        out["rose_rate"] = float(100.0 * per_env["stood"][sel].mean())
        out["fell_after_rising_rate"] = float(100.0 * fell.mean())
        out["fall_time_s"] = float(np.median(per_env["fall_time_s"][sel][fell])) if fell.any() else None
    if "near_miss" in per_env and len(succ):
        out["near_miss_rate"] = float(100.0 * per_env["near_miss"][sel].mean())
    return out
