"""Robot descriptions: `robots.get(name)` -> `RobotSpec`.

- `wheeled_biped`: armless bipedal-wheeled robot of the JiaRan class (URDF in `robots/urdf/`).
- `g1_23dof`: Unitree G1 from example-robot-data, waist roll/pitch and wrist pitch/yaw locked.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math

from .spec import RobotSpec

ROBOTS = ("wheeled_biped", "g1_23dof")
# the simulators each robot's task runs on. Not G1 in PyBullet: HoST's PD gains at 200 Hz are
# unstable on its light wrist and ankle links without joint armature, which PyBullet does not
# model (held in the air its joints reach PyBullet's 100 rad/s clamp within 0.5 s, MuJoCo's stay
# still; with zero actions in the task its bodies flew up to 6 m within 3 s; `ftsr-bench consistency
# --robot g1_23dof` fails its PD-in-air checks); `backends.make` still builds it for those checks
TASK_BACKENDS = {"wheeled_biped": ("mujoco", "pybullet"), "g1_23dof": ("mujoco",)}
_cache: dict[str, RobotSpec] = {}


def get(name: str) -> RobotSpec:
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; valid choices: {', '.join(ROBOTS)}")
    if name not in _cache:
        if name == "wheeled_biped":
            from .wheeled_biped import spec
        else:
            from .g1 import spec
        _cache[name] = spec()
    return _cache[name]


@contextlib.contextmanager
def overridden(name: str, **fields):
    """Diagnostics (e.g. motors without the torque-speed droop): inside the block every
    `get(name)` of this process returns the spec with these fields replaced; the spec is
    restored on exit. Environments built inside keep the spec they were built with."""
    base = get(name)
    _cache[name] = dataclasses.replace(base, **fields)
    try:
        yield _cache[name]
    finally:
        _cache[name] = base


def droop_free(spec: RobotSpec) -> dict:
    """The `overridden` fields of motors without the torque-speed line (full effort at any
    joint speed): `robots.overridden(name, **robots.droop_free(robots.get(name)))`."""
    return {"velocity_limit": (math.inf,) * len(spec.velocity_limit)}


__all__ = ["RobotSpec", "get", "overridden", "droop_free", "ROBOTS", "TASK_BACKENDS"]
