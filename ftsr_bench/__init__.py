"""ftsr-bench: fall recovery for armless legged robots (FTSR and compared methods) on
MuJoCo and PyBullet, on a CPU.

    import ftsr_bench
    env = ftsr_bench.make_env(backend="mujoco", num_envs=16, assist="none")   # a Gymnasium VectorEnv
    policy = ftsr_bench.load_policy("checkpoints/ftsr_hour_flat_s12.pt")      # a shipped policy
    gymnasium.make("ftsr_bench/FallRecovery-v0")                              # one env, registered here
"""
from __future__ import annotations

import os

# headless by default: MuJoCo's offscreen rendering through EGL (read when mujoco is imported)
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

from .envs import make_env, make_parallel_env, register  # noqa: E402
from .policy import load_policy  # noqa: E402

register()

__all__ = ["make_env", "make_parallel_env", "load_policy", "__version__"]
