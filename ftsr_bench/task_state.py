"""The task's whole state for an exact resume: the simulator's (MuJoCo), the per-env buffers
(the curricula's under the task's names), the rise bank, the last observation and state, and
the task's random generator. Arrays travel as torch tensors (checkpoints load with
`weights_only=True`)."""
from __future__ import annotations

import numpy as np

from backends.base import RobotState

from .rise_starts import RiseStateBank

BUFFERS = ("t", "idle", "action", "last_action", "last_last_action", "last_qvel", "commands",
           "force", "torque", "history", "_stats", "pose_idx", "pose_success", "assist_on",
           "assist_offset", "_ep_stats_off", "in_first_episode", "_stats_helped",
           "_ep_stats_pose", "rise_start", "_rise_reached", "_ep_stats_rise", "rise_bin",
           "_ep_rose", "_ep_fell_after", "_ep_stats_off_pose")


def full_state(task) -> dict:
    """{} where the backend cannot save its simulation (PyBullet: it lives in the workers)."""
    import torch
    if not hasattr(task.backend, "full_state"):
        return {}
    T = lambda x: torch.from_numpy(np.ascontiguousarray(x))  # noqa: E731
    tree = lambda d: {k: (tree(v) if isinstance(v, dict) else T(v)) for k, v in d.items()}  # noqa: E731
    st = task.state
    return {"backend": tree(task.backend.full_state()),
            "buffers": {k: T(getattr(task, k)) for k in BUFFERS},
            **({"rise_bank": {k: T(getattr(task.rise_bank, k)) for k in RiseStateBank.BUFFERS}}
               if task.rise_bank is not None else {}),
            "obs": tree(task.obs),
            "state": {f: T(getattr(st, f)) for f in st.__dataclass_fields__ if getattr(st, f) is not None},
            "rng": task.rng.bit_generator.state}


def load_full_state(task, d):
    if not d:
        return
    untree = lambda x: {k: (untree(v) if isinstance(v, dict) else v.numpy().copy()) for k, v in x.items()}  # noqa: E731
    task.backend.load_full_state(untree(d["backend"]))
    for k, v in d["buffers"].items():
        if k in BUFFERS:   # a buffer now derived (earlier runs' "_ep_stats") is skipped
            getattr(task, k)[...] = v.numpy()   # in place: the curricula hold the same arrays
    if task.rise_bank is not None and "rise_bank" in d:
        for k, v in d["rise_bank"].items():
            getattr(task.rise_bank, k)[...] = v.numpy()
    task.obs = untree(d["obs"])
    task.state = RobotState(**untree(d["state"]))
    task._refresh_derived()
    task.rng.bit_generator.state = d["rng"]
