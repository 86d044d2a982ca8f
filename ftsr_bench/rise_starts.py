"""Rise-state starts: training episodes that begin part-way up one of the policy's own rises.

Reference-state initialization (Peng et al. 2018, DeepMimic: without it the back-flip was not
learned) with the reference taken from the training itself: while an episode that started
lying rises (assisted or not), its simulator state is recorded every `RISE_RECORD_EVERY`
policy steps (task.py, 0.1 s); when it first reaches the success
height, the states from the end of the unactuated window to there enter a FIFO bank. A
fraction of the later resets (`TaskConfig.rise_starts`) then start from a state drawn from
the bank, with no assistance and no unactuated window, so the policy meets the upper part of
the rise without the lift it learned it under, at every height of the rise.

How a state is drawn (`TaskConfig.rise_start_draw`):

- "uniform": every bank state alike.
- "frontier": a reverse curriculum (Florensa et al. 2017, reverse curriculum generation). The
  bank's states fall into `HEIGHT_BINS` bins of start height between 0 and the success height.
  Each bin keeps a decayed count of its rise-start episodes and their successes
  (`record_outcome`, decayed by `OUTCOME_DECAY` per new episode). A bin is drawn with weight
  max(4 p (1 - p), FRONTIER_FLOOR), p = (successes + 0.5) / (episodes + 1), and a state
  uniformly within it. Most draws go to the heights the policy gets up from about half the
  time; heights it always or never gets up from keep a small share. As the policy masters a
  height, the frontier moves down the rise toward lying.
Every draw keeps the per-bin outcomes, so the logs show success by start height either way.

Every rise that first reaches the success height is banked. (Two variants were measured not to
help and removed, docs/notebook/removed.md: a "stratified" draw, every height bin alike, and
banking only the rises of the low-help share of the assist spread.)

With `TaskConfig.rise_start_mirror` each committed rise also enters as its mirror image
(`state_mirror`): a rise from the right side is a rise from the left, so a pose the policy
seldom gets up from still has states along its mirror pose's successful rises.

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

HEIGHT_BINS = 6          # start-height bins between 0 and the success height
OUTCOME_DECAY = 0.98     # per rise-start episode of the bin: a memory of ~50 episodes
FRONTIER_FLOOR = 0.05    # the weight a bin the policy always (or never) gets up from keeps
RISE_START_DRAWS = ("uniform", "frontier")


def state_dim(num_joints: int) -> int:
    return 13 + 2 * num_joints


def pack(state, ids, spawn) -> np.ndarray:
    """Rows of `ids` of a RobotState (see the table) as (len(ids), STATE_DIM)."""
    return np.concatenate([state.base_pos[ids] - spawn, state.base_quat[ids], state.joint_pos[ids],
                           state.base_lin_vel[ids], state.base_ang_vel[ids], state.joint_vel[ids]], -1)


def state_mirror(joints):
    """The left-right mirror (y -> -y, symmetry.py) of a packed row, given the joints' signed
    permutation: position and linear velocity polar, the quaternion (w, -x, y, -z), the body
    angular velocity pseudo, joints to their partners."""
    from .symmetry import POLAR, PSEUDO, QUAT, SignedPermutation
    sg = SignedPermutation.signs
    return SignedPermutation.concat(sg(POLAR), sg(QUAT), joints, sg(POLAR), sg(PSEUDO), joints)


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
    (episode over). `draw(k, rng)` returns k states, their origin poses and their height bins
    (see the module docstring for the draws); `record_outcome(bins, ok)` counts how
    rise-start episodes from those bins ended. All buffers are fixed-shape arrays (`BUFFERS`),
    so the task's exact resume keeps them."""

    BUFFERS = ("trace", "trace_len", "bank", "bank_pose", "counters", "bin_outcomes")

    def __init__(self, num_envs: int, dim: int, trace_len: int, capacity: int, top_height: float = 0.65,
                 draw: str = "uniform"):
        if draw not in RISE_START_DRAWS:
            raise ValueError(f"rise-start draw {draw!r} is not valid; valid choices: {', '.join(RISE_START_DRAWS)}")
        self.draw_mode = draw
        self.bin_edges = np.linspace(0.0, top_height, HEIGHT_BINS + 1)
        self.bin_outcomes = np.zeros((HEIGHT_BINS, 2))   # decayed (episodes, successes) per bin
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

    def commit(self, ids, poses, mirror=None):
        """Move the traces of `ids` (rises from `poses`) into the bank. `mirror` = (row map,
        pose map): each trace's mirror image enters too, from the mirrored pose (a rise from
        the right side is one from the left, `state_mirror`)."""
        for i, p in zip(np.asarray(ids, dtype=np.int64), np.asarray(poses, dtype=np.int64)):
            n = int(self.trace_len[i])
            if n == 0:
                continue
            self._append(self.trace[i, :n], p)
            if mirror is not None:
                self._append(mirror[0](self.trace[i, :n]), mirror[1][p])
            self.counters[2] += 1
        self.clear(ids)

    def _append(self, rows, pose):
        cap, n = len(self.bank), len(rows)
        slots = (self.counters[1] + np.arange(n)) % cap
        self.bank[slots] = rows
        self.bank_pose[slots] = pose
        self.counters[1] = (self.counters[1] + n) % cap
        self.counters[0] = min(cap, self.counters[0] + n)

    def clear(self, ids):
        self.trace_len[np.asarray(ids, dtype=np.int64)] = 0

    def bins_of(self, rows) -> np.ndarray:
        """Height bin of each state row (slot 2: base height above the spawn point)."""
        return np.clip(np.searchsorted(self.bin_edges, rows[:, 2], side="right") - 1, 0, HEIGHT_BINS - 1)

    def bin_success(self) -> np.ndarray:
        """p per bin: (successes + 0.5) / (episodes + 1), 0.5 for a bin never drawn."""
        return (self.bin_outcomes[:, 1] + 0.5) / (self.bin_outcomes[:, 0] + 1.0)

    def draw(self, k: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.size
        if self.draw_mode == "uniform":
            j = rng.integers(0, n, size=k)
        else:
            bins = self.bins_of(self.bank[:n])
            count = np.bincount(bins, minlength=HEIGHT_BINS)
            p = self.bin_success()   # frontier
            w = np.where(count > 0, np.maximum(4.0 * p * (1.0 - p), FRONTIER_FLOOR), 0.0)
            per_row = (w / np.maximum(count, 1))[bins]
            j = rng.choice(n, size=k, p=per_row / per_row.sum())
        rows = self.bank[j].copy()
        return rows, self.bank_pose[j].copy(), self.bins_of(rows)

    def record_outcome(self, bins, ok):
        """One batch of ended rise starts: each bin's counts x OUTCOME_DECAY ** (its episodes in
        the batch), then + (episodes, successes)."""
        bins = np.asarray(bins, dtype=np.int64)
        n = np.bincount(bins, minlength=HEIGHT_BINS)
        won = np.bincount(bins, weights=np.asarray(ok, dtype=np.float64), minlength=HEIGHT_BINS)
        self.bin_outcomes *= (OUTCOME_DECAY ** n)[:, None]
        self.bin_outcomes += np.stack([n, won], -1)
