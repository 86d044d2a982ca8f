"""Simulator backends behind one protocol (see `backends.base`).

`backends.make(name, robot_spec, terrain, num_envs, seed, ...)` returns a backend with
`reset`, `step`, `state`, `randomize`, `render`, `close`.
"""
from __future__ import annotations

import numbers

from .base import PHYSICS_DT, RANDOMIZABLE, RobotState

BACKENDS = ("mujoco", "pybullet")


def make(name: str, robot_spec, terrain="flat", num_envs: int = 1, seed: int = 0, **kw):
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; valid choices: {', '.join(BACKENDS)}")
    if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral) or not 1 <= num_envs <= 65536:
        raise ValueError(f"num_envs {num_envs!r} is not valid; valid: an integer 1..65536")
    num_envs = int(num_envs)   # numpy integers too
    if isinstance(robot_spec, str):
        import robots
        robot_spec = robots.get(robot_spec)
    if isinstance(terrain, str):
        from .terrain import Terrain
        terrain = Terrain.make(terrain, seed=seed)
    if name == "mujoco":
        from .mujoco import MujocoBackend
        return MujocoBackend(robot_spec, terrain, num_envs, seed, **kw)
    from .pybullet import PybulletBackend
    return PybulletBackend(robot_spec, terrain, num_envs, seed, **kw)


__all__ = ["make", "BACKENDS", "RobotState", "PHYSICS_DT", "RANDOMIZABLE"]
