"""Rise-state starts: training episodes that begin part-way up one of the policy's own rises.

Reference-state initialization (Peng et al. 2018, DeepMimic: without it the back-flip was not
learned) with the reference taken from the training itself: while an episode that started
lying rises (assisted or not), its simulator state is recorded every `RISE_RECORD_EVERY`
policy steps (task.py, 0.1 s); when it first reaches the success
height, the states from the end of the unactuated window to there enter a FIFO bank. A
fraction of the later resets (`TaskConfig.rise_starts`) then start from a state drawn
uniformly from the bank, with no assistance and no unactuated window, so the policy meets the
upper part of the rise without the lift it learned it under, at every height of the rise.

One state row (STATE_DIM = 13 + 2 J):

| slots          | what                                   | units, frame                 |
|----------------|----------------------------------------|------------------------------|
| 0:3            | base position less the env's spawn     | m, world                     |
| 3:7            | base orientation (w, x, y, z)          | body -> world                |
| 7:7+J          | joint positions, spec order            | rad                          |
| 7+J:10+J       | base linear velocity                   | m/s, world                   |
| 10+J:13+J      | base angular velocity                  | rad/s, body                  |
| 13+J:13+2J     | joint velocities                       | rad/s                        |

These are `RobotState`'s frames and `backend.reset`'s arguments, so a stored state restarts
as it was recorded on either backend. Positions are relative to the spawn point, so a state
moves to another env's tile; the bank is for flat ground (`TaskConfig` refuses other terrain).
"""
from __future__ import annotations

import numpy as np


def state_dim(num_joints: int) -> int:
    return 13 + 2 * num_joints


def pack(state, ids, spawn) -> np.ndarray:
    """Rows of `ids` of a RobotState (see the table) as (len(ids), STATE_DIM)."""
    return np.concatenate([state.base_pos[ids] - spawn, state.base_quat[ids], state.joint_pos[ids],
                           state.base_lin_vel[ids], state.base_ang_vel[ids], state.joint_vel[ids]], -1)


def unpack(rows: np.ndarray, num_joints: int, spawn) -> dict:
    """`backend.reset` keyword arguments of packed rows placed at `spawn` (len(rows), 3)."""
    J = num_joints
    return {"base_pos": rows[:, 0:3] + spawn, "base_quat": rows[:, 3:7], "joint_pos": rows[:, 7:7 + J],
            "base_lin_vel": rows[:, 7 + J:10 + J], "base_ang_vel": rows[:, 10 + J:13 + J],
            "joint_vel": rows[:, 13 + J:13 + 2 * J]}


class RiseStateBank:
    """Per-env traces of the current episode's rise and a FIFO bank of finished rises.

    `record(ids, rows)` appends one state to each env's trace; `commit(ids)` moves those
    envs' traces into the bank (oldest states overwritten first); `clear(ids)` drops traces
    (episode over). `draw(k, rng)` returns k states and their origin poses, uniform over the
    bank. All buffers are fixed-shape arrays (`BUFFERS`), so the task's exact resume keeps them."""

    BUFFERS = ("trace", "trace_len", "bank", "bank_pose", "counters")

    def __init__(self, num_envs: int, dim: int, trace_len: int, capacity: int):
        self.trace = np.zeros((num_envs, trace_len, dim))
        self.trace_len = np.zeros(num_envs, dtype=np.int64)
        self.bank = np.zeros((capacity, dim))
        self.bank_pose = np.zeros(capacity, dtype=np.int64)
        self.counters = np.zeros(3, dtype=np.int64)    # filled, next write slot, rises committed

    @property
    def size(self) -> int:
        return int(self.counters[0])

    @property
    def rises(self) -> int:
        return int(self.counters[2])

    def record(self, ids, rows):
        ids = np.asarray(ids, dtype=np.int64)
        room = self.trace_len[ids] < self.trace.shape[1]     # a full trace keeps its first states
        ids, rows = ids[room], rows[room]
        self.trace[ids, self.trace_len[ids]] = rows
        self.trace_len[ids] += 1

    def commit(self, ids, poses):
        cap = len(self.bank)
        for i, p in zip(np.asarray(ids, dtype=np.int64), np.asarray(poses, dtype=np.int64)):
            n = int(self.trace_len[i])
            if n == 0:
                continue
            slots = (self.counters[1] + np.arange(n)) % cap
            self.bank[slots] = self.trace[i, :n]
            self.bank_pose[slots] = p
            self.counters[1] = (self.counters[1] + n) % cap
            self.counters[0] = min(cap, self.counters[0] + n)
            self.counters[2] += 1
        self.clear(ids)

    def clear(self, ids):
        self.trace_len[np.asarray(ids, dtype=np.int64)] = 0

    def draw(self, k: int, rng) -> tuple[np.ndarray, np.ndarray]:
        j = rng.integers(0, self.size, size=k)
        return self.bank[j].copy(), self.bank_pose[j].copy()
