"""PettingZoo `ParallelEnv` view of the task: one agent per environment, `teacher_<i>` for
the first 3/4 (observation [o_t, x_t]) and `student_<j>` for the rest (observation: the last
H o_t, oldest first). An agent whose episode ends leaves `agents` (PettingZoo semantics); the
episode is over when all have left. `step` takes one action of shape (joints,) per agent; an
agent left out (or one that has left) gets a zero action, the default pose."""
from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from .config import TaskConfig
from .task import FallRecoveryTask


class FallRecoveryParallelEnv(ParallelEnv):
    metadata = {"name": "ftsr_fall_recovery_v0", "render_modes": ["rgb_array"]}

    def __init__(self, cfg: TaskConfig, render_mode=None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r} is not valid; valid choices: None, "
                             + ", ".join(self.metadata["render_modes"]))
        self.cfg = cfg
        self.render_mode = render_mode
        self.task = FallRecoveryTask(cfg)
        st = self.task.is_student
        self._index = {}
        ti = si = 0
        names = []
        for i in range(cfg.num_envs):
            if st[i]:
                name, si = f"student_{si}", si + 1
            else:
                name, ti = f"teacher_{ti}", ti + 1
            names.append(name)
            self._index[name] = i
        self.possible_agents = names
        self.agents = []
        t = self.task
        bound = 1e4
        self._obs_spaces = {
            "teacher": gym.spaces.Box(-bound, bound, (t.obs_dim + t.teacher_dim,), np.float32),
            "student": gym.spaces.Box(-bound, bound, (t.obs_dim * cfg.history,), np.float32)}
        self._act_space = gym.spaces.Box(-cfg.action_clip, cfg.action_clip, (t.action_dim,), np.float32)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_spaces[agent.split("_")[0]]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    def _obs(self, obs, agent):
        i = self._index[agent]
        if agent.startswith("teacher"):
            v = np.concatenate([obs["policy"][i], obs["teacher"][i]])
        else:
            v = obs["history"][i]
        return np.clip(v, -1e4, 1e4).astype(np.float32)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.task.rng = np.random.default_rng(seed)
            for a in self.possible_agents:
                self.action_space(a).seed(seed)
        obs = self.task.reset_all()
        self.agents = list(self.possible_agents)
        return {a: self._obs(obs, a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        t = self.task
        a = np.zeros((t.num_envs, t.action_dim))
        for name, act in actions.items():
            if name not in self._index:
                raise ValueError(f"agent {name!r} is not valid; valid: {self.possible_agents[0]} .. "
                                 f"{self.possible_agents[-1]} (possible_agents)")
            act = np.asarray(act, dtype=np.float64)
            if act.shape != (t.action_dim,):
                raise ValueError(f"action of {name!r} has shape {act.shape}; valid: {(t.action_dim,)}")
            a[self._index[name]] = act
        obs, rew, term, trunc, info = t.step(a)
        live = self.agents
        final = {}
        if "final_ids" in info:
            for j, i in enumerate(info["final_ids"]):
                final[int(i)] = {k: v[j] for k, v in info["final_obs"].items()}
        out_obs, out_rew, out_term, out_trunc, out_info = {}, {}, {}, {}, {}
        for name in live:
            i = self._index[name]
            # a finished agent's last observation is its final state, not the reset one
            out_obs[name] = self._obs(obs if i not in final else _rows(final[i], t.num_envs, i), name)
            out_rew[name] = float(rew[i])
            out_term[name] = bool(term[i])
            out_trunc[name] = bool(trunc[i])
            out_info[name] = {"costs": info["costs"][i], "stage": info["stage"]}
        self.agents = [n for n in live if not (out_term[n] or out_trunc[n])]
        return out_obs, out_rew, out_term, out_trunc, out_info

    def render(self):
        """Env 0's camera view: an RGB array (480, 640, 3), uint8 (with render_mode None too)."""
        return self.task.backend.render(0)

    def close(self):
        self.task.backend.close()


def _rows(final_row: dict, n: int, i: int) -> dict:
    """Place one env's final observation row at index i of otherwise empty arrays."""
    out = {}
    for k, v in final_row.items():
        arr = np.zeros((n,) + np.shape(v))
        arr[i] = v
        out[k] = arr
    return out
