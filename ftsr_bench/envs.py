"""Public environment APIs over `FallRecoveryTask`:

- `make_env(...)`: a Gymnasium 1.x `VectorEnv` (Box spaces, SAME_STEP autoreset: a finished
  env is reset inside `step`, its last observation is in `info["final_obs"]`). The vector
  observation is `o_t`; `info` carries every observation group (`groups`: policy, teacher,
  critic, history), `is_student`, `costs` (N, 2), per-term rewards (`terms`) and `stage`.
- `make_parallel_env(...)`: a PettingZoo `ParallelEnv` whose agents are `teacher_<i>`
  (observation [o_t, x_t]) and `student_<j>` (observation: the last H o_t), 3:1.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from .config import TaskConfig
from .task import FallRecoveryTask

OBS_BOUND = 1e4


def _box(dim, bound=OBS_BOUND):
    return gym.spaces.Box(-bound, bound, shape=(dim,), dtype=np.float32)


class FallRecoveryVectorEnv(VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, cfg: TaskConfig, render_mode=None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r} is not valid; valid choices: None, "
                             + ", ".join(self.metadata["render_modes"]))
        self.cfg = cfg
        self.task = FallRecoveryTask(cfg)
        self.num_envs = cfg.num_envs
        self.render_mode = render_mode
        self.single_observation_space = _box(self.task.obs_dim)
        clip = cfg.action_clip
        self.single_action_space = gym.spaces.Box(-clip, clip, shape=(self.task.action_dim,), dtype=np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)

    def _info(self, obs, extra=None):
        info = {"groups": {k: v.astype(np.float32) for k, v in obs.items()},
                "is_student": self.task.is_student.copy()}
        if extra:
            info.update(extra)
        return info

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.task.rng = np.random.default_rng(seed)
            self._np_random = self.task.rng
        obs = self.task.reset_all()
        return np.clip(obs["policy"], -OBS_BOUND, OBS_BOUND).astype(np.float32), self._info(obs)

    def step(self, actions):
        obs, reward, term, trunc, tinfo = self.task.step(actions)
        info = self._info(obs, {k: tinfo[k] for k in ("terms", "costs", "stage", "height", "force")})
        if "final_ids" in tinfo:
            ids = tinfo["final_ids"]
            final = np.empty(self.num_envs, dtype=object)
            mask = np.zeros(self.num_envs, dtype=bool)
            for j, i in enumerate(ids):
                final[i] = tinfo["final_obs"]["policy"][j].astype(np.float32)
            mask[ids] = True
            info["final_obs"], info["_final_obs"] = final, mask
            info["final_obs_groups"] = {k: v.astype(np.float32) for k, v in tinfo["final_obs"].items()}
            # every per-episode result the task reports (final_height, final_success, ...): a
            # fixed list here once dropped final_success, and self-imitation failed on it
            for k, v in tinfo.items():
                if k.startswith("final_") and k != "final_obs":
                    info[k] = v
            info["final_ids"] = ids
        return (np.clip(obs["policy"], -OBS_BOUND, OBS_BOUND).astype(np.float32), reward.astype(np.float64),
                term, trunc, info)

    def mirror_maps(self):
        """The task's left-right mirror of each observation group and the action (symmetry.py)."""
        return self.task.mirror_maps()

    def render(self):
        """Env 0's camera view: an RGB array (480, 640, 3), uint8 (with render_mode None too)."""
        return self.task.backend.render(0)

    def close(self, **kw):
        self.task.backend.close()


def make_env(robot="wheeled_biped", backend="mujoco", terrain="flat", num_envs=64, seed=0, render_mode=None, **kw):
    """Gymnasium VectorEnv of the fall-recovery task; render_mode: None or "rgb_array"; extra
    keywords go to `TaskConfig`."""
    return FallRecoveryVectorEnv(TaskConfig(robot=robot, backend=backend, terrain=terrain,
                                            num_envs=num_envs, seed=seed, **kw), render_mode=render_mode)


def make_parallel_env(robot="wheeled_biped", backend="mujoco", terrain="flat", num_envs=8, seed=0, render_mode=None,
                      **kw):
    """PettingZoo ParallelEnv of the task (agents teacher_<i>, student_<j>); render_mode: None or
    "rgb_array"; extra keywords go to `TaskConfig`."""
    from .parallel import FallRecoveryParallelEnv
    return FallRecoveryParallelEnv(TaskConfig(robot=robot, backend=backend, terrain=terrain,
                                              num_envs=num_envs, seed=seed, **kw), render_mode=render_mode)

