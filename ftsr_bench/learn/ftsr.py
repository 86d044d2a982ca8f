"""FTSR: PPO with one cost critic per constraint (C1 force, C2 torque) and the mixed
advantage (docs/architecture.md, "Learners"):

    A_bar = std(A_r) - sum_i beta_i (J_i + std(A_Ci) / (1 - gamma))

J_i is the sample's discounted cost-to-go (the cost return). After t_tag the costs vanish
and A_bar = std(A_r). Teacher/student routing and the student MSE epochs are in `PPO`.
The learner also drives the task's training hooks: the stage decision after each rollout
and the iteration counter of the force schedule.
"""
from __future__ import annotations

import numpy as np
import torch

from ..config import POSES
from ..rewards import REWARD_GROUPS
from .imitation import EpisodeTraces, GroupedReplay, SuccessReplay, history_windows, imitation_loss
from .ppo import PPO, standardize


class TaskPPO(PPO):
    """PPO on the fall-recovery task: logs every reward term, drives stage and force schedule;
    with `imitation_coef` > 0, self-imitation of its own (nearly) unassisted rises."""

    def __init__(self, vec_env, cfg, seed=0):
        self.task = vec_env.task
        super().__init__(vec_env, cfg, seed)
        self.traces = self.replay = None
        if cfg.imitation_coef > 0:
            groups = {k: self.dims[k] for k in ("policy", "teacher") if k in self.dims}
            self.history_len = self.dims["history"] // self.dims["policy"] if "history" in self.dims else 0
            self.traces = EpisodeTraces(self.num_envs, self.task.max_steps, groups, self.action_dim)
            replay_dims = dict(groups, **({"history": self.dims["history"]} if self.history_len else {}))
            if cfg.imitation_per_pose:   # one FIFO per fallen pose
                self.replay = GroupedReplay(len(POSES), cfg.imitation_capacity, replay_dims, self.action_dim,
                                            draw=cfg.imitation_pose_draw)
            else:
                self.replay = SuccessReplay(cfg.imitation_capacity, replay_dims, self.action_dim)
        self._kept = 0
        self._reset_logs()

    # -- self-imitation (learn/imitation.py) ---------------------------------------------------
    def _keep_episode(self, i: int, pose: int = 0):
        """Env i's finished episode into the replay: from the end of the unactuated window to
        imitation_tail steps after its first step above the success height (`pose`: its
        fallen pose, the replay's group with imitation_per_pose)."""
        obs, actions, height = self.traces.take(i)
        above = torch.nonzero(height > self.task.spec.success_height).squeeze(-1)
        start = self.task.unactuated_steps
        end = min(len(height), int(above[0]) + 1 + self.cfg.imitation_tail) if len(above) else 0
        if end <= start:
            return
        samples = {k: v[start:end] for k, v in obs.items()}
        if self.history_len:
            samples["history"] = history_windows(obs["policy"], self.history_len)[start:end]
        samples["is_student"] = self.obs["is_student"][i].expand(end - start)   # fixed per env
        if self.cfg.imitation_per_pose:
            self.replay.add(samples, actions[start:end], group=pose)
        else:
            self.replay.add(samples, actions[start:end])
        self._kept += 1

    def auxiliary_loss(self):
        cfg = self.cfg
        if self.replay is None or len(self.replay) < cfg.imitation_min_samples:
            return None
        obs, actions = self.replay.sample(cfg.imitation_batch)
        o = self.policy.prepare(obs)
        o.pop("history", None)
        with self._autocast():
            mean = self.policy.act_mean(o)
        return cfg.imitation_coef * imitation_loss(mean.float(), self.policy.std(), actions)

    def kl_target(self) -> float:
        """PPOConfig.desired_kl_unassisted while the help is off (the force scale s at 0)."""
        if self.cfg.desired_kl_unassisted is not None and self.task.force_scale == 0.0:
            return self.cfg.desired_kl_unassisted
        return self.cfg.desired_kl

    def _reset_logs(self):
        self._term_sums = {}
        self._cost_sum = np.zeros(2)
        self._n_steps = 0
        self._height_sum = 0.0
        self._succ_sum = 0.0

    def _rewards(self, reward, info):
        if not self.cfg.reward_groups:
            return self._t(reward).view(-1, 1)
        terms = info["terms"]
        return self._t(np.stack([sum(terms[t] for t in REWARD_GROUPS[g] if t in terms)
                                 for g in self.cfg.reward_groups], -1))

    def _on_step(self, obs, actions, info):
        if self.traces is not None:   # self-imitation: every env's running episode
            self.traces.record(obs, actions, self._t(info["height"]))
        for k, v in info["terms"].items():
            self._term_sums[k] = self._term_sums.get(k, 0.0) + float(v.mean())
        self._cost_sum += info["costs"].mean(0)
        self._height_sum += float(info["height"].mean())
        self._succ_sum += float((info["height"] > self.task.spec.success_height).mean())
        self._n_steps += 1

    def _on_episode_end(self, info, ids):
        if self.traces is not None:
            # episodes begun part-way up a recorded rise (TaskConfig.rise_starts) are not rises from lying
            rise = info.get("final_rise_start", np.zeros(len(ids), dtype=bool))
            keep = (info["final_success"]     # the task's rule (TaskConfig.episode_success)
                    & (info["final_assist_scale"] <= self.cfg.imitation_max_scale + 1e-9)
                    & ~info["final_first_episode"] & ~rise)
            poses = info.get("final_pose", np.zeros(len(ids), dtype=np.int64))
            for j in np.flatnonzero(keep):
                self._keep_episode(int(ids[j]), int(poses[j]))
            self.traces.clear(torch.as_tensor(ids))

    def iterate(self):
        self.task.iteration = self.iteration    # the time schedule s = clip(1 - it / t_tag)
        stats = super().iterate()
        rollout = self.task.end_rollout(self.iteration)
        n = max(self._n_steps, 1)
        stats.update({f"reward/{k}": v / n for k, v in self._term_sums.items()})
        stats.update({"sim_failures": self.task.sim_failures, "cost/force": self._cost_sum[0] / n, "cost/torque": self._cost_sum[1] / n,
                      "height/mean": self._height_sum / n, "success_proxy": self._succ_sum / n,
                      "force/mean_N": rollout["mean_force"], "stage": rollout["stage"],
                      "frac_above_h1": rollout["frac_above_h1"], "frac_above_h2": rollout["frac_above_h2"],
                      "assisted_frac_above_h2": rollout["assisted_frac_above_h2"],
                      "force/scale": self.task.force_scale})
        stats.update({k: v for k, v in rollout.items()
                      if k.startswith(("pose_success/", "unassisted_success/", "assisted_success/", "force_scale/", "rise_bank/", "rise_start_success/"))
                      or k.endswith("_episode_success")})
        if self.replay is not None:   # every iteration, so progress.csv has the columns from row 1
            stats.setdefault("loss/auxiliary", 0.0)
            stats.update({"imitation/kept_episodes": self._kept, "imitation/replay_episodes": self.replay.episodes,
                          "imitation/replay_samples": len(self.replay)})
            self._kept = 0
        if self.task.curriculum is not None:
            stats["force/curriculum_N"] = float(self.task.curriculum.force.mean())   # the envs' mean
            stats["force/rescale"] = float(self.task.curriculum.rescale.mean())
        self._reset_logs()
        return stats

    def state_dict(self):
        d = super().state_dict()
        d["task"] = self.task.state_dict()
        if self.replay is not None:   # exact resume: the running episodes' traces too
            d["imitation"] = {"traces": self.traces.state_dict(), "replay": self.replay.state_dict()}
        return d

    def load_state_dict(self, d, weights_only_policy=False):
        super().load_state_dict(d, weights_only_policy)
        if not weights_only_policy:
            self.task.load_state_dict(d["task"])
            if self.replay is not None and "imitation" in d:
                self.traces.load_state_dict(d["imitation"]["traces"])
                self.replay.load_state_dict(d["imitation"]["replay"])


class FTSR(TaskPPO):
    def _num_costs(self, info):
        return 2 if self.cfg.use_costs and any(self.cfg.cost_beta) else 0

    def _costs(self, info):
        return self._t(info["costs"]) if self.num_costs else None

    def combine_advantages(self, b):
        a = super().combine_advantages(b)
        if not self.num_costs:
            return a
        g = self.cfg.gamma
        for i, beta in enumerate(self.cfg.cost_beta):
            adv_c = b["adv_c"][..., i]
            if beta == 0 or float(b["costs"][..., i].abs().max()) == 0.0:
                continue   # assistance over: the cost term vanishes
            a = a - beta * (b["ret_c"][..., i] + standardize(adv_c) / (1 - g))
        return a

    def _iteration_stats(self, b):
        return {"adv/mean": float(b["advantages"].mean()), "adv/std": float(b["advantages"].std())}


__all__ = ["TaskPPO", "FTSR"]
