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


class FallRecoveryEnv(gym.Env):
    """One env of the task as a plain `gymnasium.Env` (`gymnasium.make("ftsr_bench/FallRecovery-v0")`):
    observation o_t (31,) for the wheeled biped, action (8,) in [-4, 4], reward the stage's
    Table II sum; `terminated` on lying idle past idle_s, `truncated` at the episode's end. The
    task resets itself at an episode's end; `step` returns the final observation, and the next
    `reset` starts the fresh episode. `info` carries the observation groups as `make_env`'s."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, render_mode=None, **kw):
        self.vec = make_env(num_envs=1, render_mode=render_mode, **kw)
        self.render_mode = render_mode
        self.observation_space = self.vec.single_observation_space
        self.action_space = self.vec.single_action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, info = self.vec.reset(seed=seed)
        return obs[0], {k: v for k, v in info.items() if k != "is_student"}

    def step(self, action):
        obs, reward, term, trunc, info = self.vec.step(np.asarray(action, dtype=np.float64)[None])
        if term[0] or trunc[0]:
            obs = info["final_obs"][0][None]
        return obs[0], float(reward[0]), bool(term[0]), bool(trunc[0]), {k: info[k] for k in ("stage", "height")}

    def render(self):
        return self.vec.render()

    def close(self):
        self.vec.close()


def make_env(robot="wheeled_biped", backend="mujoco", terrain="flat", num_envs=64, seed=0, render_mode=None,
             assist="guidance", **task_settings):
    """The fall-recovery task as a Gymnasium `VectorEnv` of `num_envs` robots.

    The assist is on by default (`assist="guidance"`: Eq. 4's force and torque at the base, at
    the paper's time factor s = 1 until a learner lowers it), so zero actions float the robot to
    about 0.6 m; `assist="none"` is the task without help, as the evaluation protocol runs it
    (`"curriculum"`: HoST's force curriculum).

    robot: "wheeled_biped" or "g1_23dof"; backend: "mujoco" or "pybullet" (G1: MuJoCo only);
    terrain: "flat", "slope", "steps", "discrete", "rough", "mixed", or types joined by "+";
    seed: terrain, resets and domain randomization; render_mode: None or "rgb_array" (env 0's
    camera). Any other keyword is a `TaskConfig` field (e.g. `pose="back"`, `randomize=False`,
    `episode_s=10.0`), validated there. Observations: `o_t` as the vector observation; `info`
    holds every group (`groups`: policy, teacher, critic, history), `is_student`, `costs`,
    per-term rewards (`terms`) and `stage`. Autoreset is SAME_STEP: a finished env is reset
    inside `step`, its last observation in `info["final_obs"]`.

        env = ftsr_bench.make_env(backend="pybullet", num_envs=16, assist="none")
        obs, info = env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(np.zeros((16, 8)))
    """
    return FallRecoveryVectorEnv(TaskConfig(robot=robot, backend=backend, terrain=terrain, num_envs=num_envs,
                                            seed=seed, assist=assist, **task_settings), render_mode=render_mode)


def make_parallel_env(robot="wheeled_biped", backend="mujoco", terrain="flat", num_envs=8, seed=0, render_mode=None,
                      assist="guidance", **task_settings):
    """The task as a PettingZoo `ParallelEnv`: agents `teacher_<i>` (observation [o_t, x_t]) and
    `student_<j>` (the last H o_t), 3:1. The assist is on by default as in `make_env`
    (`assist="none"` turns it off); the other arguments are `make_env`'s."""
    from .parallel import FallRecoveryParallelEnv
    return FallRecoveryParallelEnv(TaskConfig(robot=robot, backend=backend, terrain=terrain, num_envs=num_envs,
                                              seed=seed, assist=assist, **task_settings), render_mode=render_mode)


def register() -> None:
    """`ftsr_bench/FallRecovery-v0` in Gymnasium's registry: `gymnasium.make` gives one env
    (FallRecoveryEnv), `gymnasium.make_vec(..., num_envs=N, vectorization_mode="vector_entry_point")`
    the batched one (make_env); keywords as `make_env`'s."""
    if "ftsr_bench/FallRecovery-v0" not in gym.registry:
        gym.register("ftsr_bench/FallRecovery-v0", entry_point="ftsr_bench.envs:FallRecoveryEnv",
                     vector_entry_point="ftsr_bench.envs:make_env", disable_env_checker=True)
