"""The batched task as an rsl_rl `VecEnv` (rsl-rl-lib's current API: TensorDict observations).

    from rsl_rl.runners import OnPolicyRunner
    from ftsr_bench.integrations.rsl_rl import RslRlVecEnv, train_cfg
    env = RslRlVecEnv(num_envs=512, terrain="flat")    # make_env's keywords; the assist is on by default
    OnPolicyRunner(env, train_cfg(), log_dir="runs/rsl").learn(num_learning_iterations=1500)

Observation groups: "policy" (o_t, the actor's) and "critic" (the privileged state: o_t, the
teacher input x_t and the critic state s_t). `extras` carries "time_outs" and "final_obs" (the
groups after each finished episode's last action).
"""
from __future__ import annotations

import numpy as np

try:
    import torch
    from rsl_rl.env import VecEnv
    from tensordict import TensorDict
except ImportError as e:   # the optional extra
    raise ImportError("RslRlVecEnv needs rsl-rl-lib: pip install 'ftsr-bench[rsl_rl]'") from e

from ..envs import make_env


def _critic(groups):
    return np.concatenate([groups["policy"], groups["teacher"], groups["critic"]], -1)


class RslRlVecEnv(VecEnv):
    def __init__(self, **make_env_kwargs):
        self.env = make_env(**make_env_kwargs)
        self.task = self.env.task
        self.num_envs, self.num_actions = self.env.num_envs, self.task.action_dim
        self.max_episode_length = self.task.max_steps
        self.device = "cpu"
        self.cfg = self.env.cfg
        _, info = self.env.reset(seed=self.cfg.seed)
        self._obs = self._groups(info["groups"])

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return torch.from_numpy(self.task.t)

    @episode_length_buf.setter
    def episode_length_buf(self, value):   # the runner's random initial episode lengths
        self.task.t[:] = np.asarray(torch.as_tensor(value).cpu(), dtype=np.int64).clip(0, self.max_episode_length - 1)

    def _groups(self, groups) -> TensorDict:
        return TensorDict({"policy": torch.as_tensor(groups["policy"], dtype=torch.float32),
                           "critic": torch.as_tensor(_critic(groups), dtype=torch.float32)},
                          batch_size=[len(groups["policy"])])

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor):
        obs, reward, terminated, truncated, info = self.env.step(actions.detach().cpu().numpy().astype(np.float64))
        self._obs = self._groups(info["groups"])
        extras = {"time_outs": torch.as_tensor(truncated & ~terminated),
                  "log": {"/task/height": float(info["height"].mean())}}
        if "final_ids" in info:
            final = {k: v.copy() for k, v in info["groups"].items()}
            for k, v in info["final_obs_groups"].items():
                final[k][info["final_ids"]] = v
            extras["final_obs"] = self._groups(final)
        return self._obs, torch.as_tensor(reward, dtype=torch.float32), torch.as_tensor(terminated | truncated), extras


def train_cfg(num_steps_per_env: int = 24, hidden=(256, 128, 64)) -> dict:
    """An OnPolicyRunner configuration for the task: rsl_rl's PPO with this suite's PPO defaults
    (PPOConfig: 5 epochs x 4 minibatches, clip 0.2, entropy 0.01, lr 1e-3 adapted to a KL of 0.01)."""
    model = {"class_name": "rsl_rl.models.MLPModel", "hidden_dims": list(hidden), "activation": "elu",
             "obs_normalization": True}
    return {"num_steps_per_env": num_steps_per_env, "save_interval": 50, "obs_groups": {"actor": ["policy"],
                                                                                         "critic": ["critic"]},
            "actor": {**model, "distribution_cfg": {"class_name": "rsl_rl.modules.distribution.GaussianDistribution"}},
            "critic": dict(model),
            "algorithm": {"class_name": "rsl_rl.algorithms.PPO", "num_learning_epochs": 5, "num_mini_batches": 4,
                          "clip_param": 0.2, "gamma": 0.99, "lam": 0.95, "entropy_coef": 0.01,
                          "learning_rate": 1e-3, "schedule": "adaptive", "desired_kl": 0.01},
            "logger": "tensorboard", "multi_gpu": None}
