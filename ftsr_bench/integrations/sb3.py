"""The batched task as a Stable-Baselines3 `VecEnv` (one simulator batch, no Python loop per env).

    from stable_baselines3 import PPO
    from ftsr_bench.integrations.sb3 import SB3VecEnv
    env = SB3VecEnv(num_envs=64, terrain="flat")      # make_env's keywords; the assist is on by default
    PPO("MlpPolicy", env, n_steps=24, batch_size=384).learn(100_000)

Observations are o_t; an env that ends is reset inside the step (SB3's convention), its last
observation in `infos[i]["terminal_observation"]` and `TimeLimit.truncated` set for time-outs.
"""
from __future__ import annotations

import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as e:   # the optional extra
    raise ImportError("SB3VecEnv needs Stable-Baselines3: pip install 'ftsr-bench[sb3]'") from e

from ..envs import make_env


class SB3VecEnv(VecEnv):
    def __init__(self, **make_env_kwargs):
        self.env = make_env(**make_env_kwargs)
        super().__init__(self.env.num_envs, self.env.single_observation_space, self.env.single_action_space)
        self._actions = None

    def reset(self):
        seed = self._seeds[0] if getattr(self, "_seeds", None) and self._seeds[0] is not None else None
        obs, _ = self.env.reset(seed=seed)
        self._reset_seeds()
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions, dtype=np.float64)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        dones = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def close(self):
        self.env.close()

    def _indices(self, indices):
        return range(self.num_envs) if indices is None else ([indices] if isinstance(indices, int) else indices)

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.env, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.env, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self.env, method_name)(*args, **kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._indices(indices)]
