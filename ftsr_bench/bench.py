"""`ftsr-bench bench-sim`: simulator throughput in one run, on the same compiled worlds and N.

- raw:     the bare engine stepping the same physics substeps (MuJoCo: `Batch.step`, one
           substep per call as the backend must, to run the PD law at physics rate; PyBullet:
           a bare `stepSimulation` loop in the same worker processes); no project code.
- backend: `backend.step` (shared actuation on every substep, base wrench, state read).
- task:    the full task step (observations, rewards, force, resets) with zero actions.
Rates are physics steps per second summed over envs (env_steps_per_s: policy steps, each 4
physics steps). `ratio` = backend / raw; `task_ratio` = 4 env_steps / backend.
"""
from __future__ import annotations

import time

import numpy as np

import backends
import robots

from .config import TaskConfig
from .task import DECIMATION, FallRecoveryTask


ROUNDS = 5


def _lying(spec, be, n):
    from .rotations import quat_from_euler
    pos, _ = be.terrain.spawn_points(n)
    pos[:, 2] += spec.lying_height_max + 0.05
    quat = quat_from_euler(np.zeros(n), np.full(n, -np.pi / 2), np.zeros(n))
    be.reset(np.arange(n), pos, quat, np.tile(spec.arr("default_joint_pos"), (n, 1)))


def _time(fn, steps, repeats=3):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_sim(backend: str, robot: str, num_envs: int, steps: int = 200, terrain: str = "flat") -> dict:
    # the task's configuration first: a pair it refuses is refused before the engine timings
    task_cfg = TaskConfig(robot=robot, backend=backend, terrain=terrain, num_envs=num_envs,
                          randomize=True, student_fraction=0.25)
    spec = robots.get(robot)
    be = backends.make(backend, spec, terrain, num_envs)
    n = num_envs
    _lying(spec, be, n)
    q = np.tile(spec.arr("default_joint_pos"), (n, 1))
    w = np.zeros((n, len(spec.wheel_joints)))
    wrench = (np.zeros((n, 3)), np.zeros((n, 3)))
    for _ in range(150):   # settle onto the ground: contacts as in training, at rest
        be.step(q, w, wrench)
    snapshot = be.get_state()

    def backend_step():
        be.step(q, w, wrench, substeps=DECIMATION)
        be.state()

    def raw_step():
        be.raw_step(DECIMATION)

    # alternate raw and backend from the same state so both see the same contacts; best of 5
    # rounds (on this shared 2-core VM single rounds vary by +-10 %; the best filters bursts)
    t_raw = t_be = np.inf
    for _ in range(ROUNDS):
        be.set_state(snapshot)
        t_raw = min(t_raw, _time(raw_step, steps, repeats=1))
        be.set_state(snapshot)
        t_be = min(t_be, _time(backend_step, steps, repeats=1))
    res = {"backend": backend, "robot": robot, "terrain": terrain, "num_envs": n, "steps": steps,
           "raw_steps_per_s": n * steps * DECIMATION / t_raw,
           "backend_steps_per_s": n * steps * DECIMATION / t_be}
    single = be.raw_single_thread_rate(snapshot, steps * DECIMATION) if hasattr(be, "raw_single_thread_rate") else None
    if single:
        res["raw_single_thread_steps_per_s"] = single
        res["thread_speedup"] = res["raw_steps_per_s"] / single
    fused = be.raw_fused_rate(snapshot, steps, DECIMATION) if hasattr(be, "raw_fused_rate") else None
    if fused:
        res["raw_fused_steps_per_s"] = fused
    res["workers"] = getattr(be, "num_workers", getattr(be, "nthread", None))
    be.close()
    task = FallRecoveryTask(task_cfg)
    zeros = np.zeros((n, task.action_dim))
    for _ in range(40):
        task.step(zeros)
    t_task = _time(lambda: task.step(zeros), steps, repeats=2)
    task.backend.close()
    res["env_steps_per_s"] = n * steps / t_task
    res["ratio"] = res["backend_steps_per_s"] / res["raw_steps_per_s"]
    res["task_ratio"] = res["env_steps_per_s"] * DECIMATION / res["backend_steps_per_s"]
    return res


def format_table(r: dict) -> str:
    rows = [("raw engine", r["raw_steps_per_s"], "physics steps/s")]
    if "raw_fused_steps_per_s" in r:
        rows.append(("raw engine, 4 substeps per call", r["raw_fused_steps_per_s"], "physics steps/s (info)"))
    if "raw_single_thread_steps_per_s" in r:
        rows.append(("raw engine, 1 thread/process", r["raw_single_thread_steps_per_s"], "physics steps/s"))
    rows += [("backend step", r["backend_steps_per_s"], "physics steps/s"),
             ("task step", r["env_steps_per_s"], "env steps/s (x4 physics)")]
    lines = [f"bench-sim  backend={r['backend']} robot={r['robot']} terrain={r['terrain']} "
             f"num_envs={r['num_envs']}", f"{'':34s}{'rate':>12s}  unit"]
    lines += [f"{name:34s}{v:12,.0f}  {u}" for name, v, u in rows]
    lines.append(f"backend / raw = {r['ratio']:.3f}   task x4 / backend = {r['task_ratio']:.3f}"
                 + (f"   threads speed-up = {r['thread_speedup']:.2f}" if "thread_speedup" in r else ""))
    return "\n".join(lines)
