"""ftsr-bench: fall recovery for armless legged robots (FTSR and compared methods) on
MuJoCo and PyBullet, on a CPU."""
from __future__ import annotations

__version__ = "0.1.0"


def make_env(*args, **kw):
    from .envs import make_env as _m
    return _m(*args, **kw)


def make_parallel_env(*args, **kw):
    from .envs import make_parallel_env as _m
    return _m(*args, **kw)


__all__ = ["make_env", "make_parallel_env", "__version__"]
