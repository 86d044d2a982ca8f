"""`load_policy(path)`: a trained policy that acts in either simulator.

    import ftsr_bench
    policy = ftsr_bench.load_policy("checkpoints/ftsr_hour_flat_s12.pt")
    env = policy.make_env(backend="pybullet", num_envs=8)     # the evaluation protocol's task
    obs, info = env.reset(seed=0)
    for _ in range(500):                                      # 10 s at 50 Hz
        obs, reward, terminated, truncated, info = env.step(policy.act(info["groups"]))

`act` takes the task's observation groups (`info["groups"]` of `make_env`, or the task's own
`obs`): the deployable student path reads `policy` (o_t) and `history` (the last 5 o_t), the
privileged teacher path of `rma_teacher` its `teacher` group too. Actions are deterministic (the
Gaussian's mean), (N, joints) in the task's action units.
"""
from __future__ import annotations

import numpy as np


class Policy:
    def __init__(self, path):
        import baselines

        from .evaluate import policy_from_checkpoint
        self.path = str(path)
        self.net, self.task_config, self.learner_config, d = policy_from_checkpoint(path)
        self.method = d["method"]
        self.iteration = int(d["state"].get("iteration", 0))
        method = baselines.METHODS.get(self.method)
        self.as_teacher = bool(method and method.eval_as_teacher)

    def act(self, groups: dict) -> np.ndarray:
        """Actions (N, J) from observation groups (arrays with a leading env axis)."""
        from .evaluate import policy_actions
        return policy_actions(self.net, {k: np.asarray(v) for k, v in groups.items() if k != "is_student"},
                              self.as_teacher)

    def make_env(self, backend="mujoco", terrain="flat", num_envs=8, seed=0, render_mode=None, **protocol):
        """A `make_env` VectorEnv of this policy's robot and task as the evaluation protocol runs
        it (no assist, every training-only setting off; `evaluate.eval_config`'s keywords, e.g.
        `pose="back"`, go in `protocol`)."""
        from backends.terrain import spawn_type_of

        from .envs import FallRecoveryVectorEnv
        from .evaluate import eval_config
        cfg = eval_config(self.task_config, backend, terrain, num_envs, seed, as_teacher=self.as_teacher,
                          spawn_type=spawn_type_of(terrain), **protocol)
        return FallRecoveryVectorEnv(cfg, render_mode=render_mode)

    def __repr__(self):
        return (f"Policy({self.path!r}: {self.method}, {self.task_config.robot}, iteration {self.iteration}, "
                f"{'teacher' if self.as_teacher else 'student'} path)")


def load_policy(path) -> Policy:
    """The policy of a checkpoint file (`ftsr-bench train`'s, or a shipped one in checkpoints/)."""
    return Policy(path)
