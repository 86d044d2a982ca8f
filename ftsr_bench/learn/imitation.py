"""Success replay for self-imitation (Oh et al., 2018, "Self-Imitation Learning", in its
filtered form): the training policy's own episodes that got up with (almost) no help are kept,
and the actor is pulled toward the actions it took in them.

    L_imit = c_I E_{(o, a) ~ D} [ 1/2 sum_j ((a_j - mu_j(o)) / sigma_j)^2 ]    (sigma detached)

the mean part of -log pi(a | o) over D, the replayed samples. SIL weights each sample by
max(R - V(s), 0); here the weight is 1 for every sample of a kept episode and 0 otherwise,
the episode's success (TaskConfig.episode_success's rule) standing in for R > V. Why:
unassisted rises appear in training rollouts once in tens of iterations (~1 % of the
unassisted episodes near the help's floor), and PPO's one-pass use of them did not keep
what was found (docs/notebook/sixty_minute_attempts.md: 13 % unassisted at 32 minutes, 0 % three minutes later).

What is stored per env while an episode runs (`EpisodeTraces`): the observation groups the
actor reads (the policy observation and the teacher's privileged input; the student history
is rebuilt from the policy observations, exactly as the task builds it: the last H frames,
zeros before the episode's first), the sampled action, the base height after the step. An
episode is kept from the end of its unactuated window to `tail` steps after it first reached
the success height (the rise and the catch, not the standing that follows).
"""
from __future__ import annotations

import torch

from .config import IMITATION_POSE_DRAWS


class EpisodeTraces:
    """Per-env trace of the running episode, (N, max_len, ...) tensors, written one step at a
    time; `take(i)` returns env i's trace so far and `clear(ids)` starts new ones."""

    def __init__(self, num_envs: int, max_len: int, dims: dict, action_dim: int):
        self.max_len = max_len
        self.obs = {k: torch.zeros(num_envs, max_len, d) for k, d in dims.items()}
        self.actions = torch.zeros(num_envs, max_len, action_dim)
        self.height = torch.zeros(num_envs, max_len)
        self.length = torch.zeros(num_envs, dtype=torch.long)

    def record(self, obs: dict, actions, height):
        """One step of every env: the observation the action was taken on, the action, the
        height after it. Steps past max_len (not expected: episodes end at max_steps) are dropped."""
        rows = torch.nonzero(self.length < self.max_len).squeeze(-1)
        pos = self.length[rows]
        for k, buf in self.obs.items():
            buf[rows, pos] = obs[k][rows]
        self.actions[rows, pos] = actions[rows]
        self.height[rows, pos] = height[rows]
        self.length[rows] += 1

    def take(self, i: int):
        n = int(self.length[i])
        return {k: v[i, :n] for k, v in self.obs.items()}, self.actions[i, :n], self.height[i, :n]

    def clear(self, ids):
        self.length[ids] = 0

    def state_dict(self):
        return {"obs": self.obs, "actions": self.actions, "height": self.height, "length": self.length}

    def load_state_dict(self, d):
        for k in self.obs:
            self.obs[k].copy_(d["obs"][k])
        for k in ("actions", "height", "length"):
            getattr(self, k).copy_(d[k])


def history_windows(policy_obs, history_len: int):
    """(L, D) policy observations of one episode -> (L, H D) student histories: row t holds
    frames t - H + 1 .. t, oldest first, zeros before the episode's first (the task's rule)."""
    L, D = policy_obs.shape
    padded = torch.cat([policy_obs.new_zeros(history_len - 1, D), policy_obs], 0)
    return padded.unfold(0, history_len, 1).transpose(1, 2).reshape(L, history_len * D)


class SuccessReplay:
    """FIFO of (observation groups, action) samples from kept episodes, capacity samples."""

    def __init__(self, capacity: int, dims: dict, action_dim: int):
        self.capacity = capacity
        self.obs = {k: torch.zeros(capacity, d) for k, d in dims.items()}
        self.obs["is_student"] = torch.zeros(capacity, dtype=torch.bool)
        self.actions = torch.zeros(capacity, action_dim)
        self.size = 0
        self.head = 0           # next row to write
        self.episodes = 0       # kept episodes so far

    def __len__(self):
        return self.size

    def add(self, obs: dict, actions):
        """Append one episode's samples (rows of equal length), overwriting the oldest."""
        n = actions.shape[0]
        if n == 0:
            return
        if n > self.capacity:   # keep its last `capacity` samples
            obs, actions, n = {k: v[-self.capacity:] for k, v in obs.items()}, actions[-self.capacity:], self.capacity
        rows = (self.head + torch.arange(n)) % self.capacity
        for k, buf in self.obs.items():
            buf[rows] = obs[k]
        self.actions[rows] = actions
        self.head = int((self.head + n) % self.capacity)
        self.size = min(self.capacity, self.size + n)
        self.episodes += 1

    def sample(self, batch: int):
        """A uniform batch (with replacement; torch's global generator, saved with the learner)."""
        idx = torch.randint(self.size, (batch,))
        return {k: v[idx] for k, v in self.obs.items()}, self.actions[idx]

    def state_dict(self):
        # clones: torch.save writes a view's whole storage (the full capacity)
        return {"obs": {k: v[:self.size].clone() for k, v in self.obs.items()}, "actions": self.actions[:self.size].clone(),
                "head": self.head, "episodes": self.episodes}

    def load_state_dict(self, d):
        n = d["actions"].shape[0]
        for k, buf in self.obs.items():
            buf[:n] = d["obs"][k]
        self.actions[:n] = d["actions"]
        self.size, self.head, self.episodes = n, int(d["head"]), int(d["episodes"])


class GroupedReplay:
    """One `SuccessReplay` per group (here: the fallen pose), capacity / groups samples each;
    a batch draws equally from the groups that hold samples. Why: with one FIFO, the pose the
    policy rises from most often (front) fills the replay and its rises pull the shared actor
    away from the rarer ones (docs/notebook/sixty_minute_attempts.md: the back pose's assisted rise fell from 100 % to 25 %).
    Measured (docs/notebook/sixty_minute_attempts.md, eighth session): equal shares from FIFOs of very unequal size (front
    5,000 samples, the rest ~70-1,100) made the `--desired-kl 0.02` run worse, 0-1 % where it
    had 36 %. `draw="size"`: a batch is uniform over all stored samples instead, so only the
    per-pose capacity (the commonest pose cannot push the others' rises out of the FIFO)
    differs from one replay. Measured on the same run (ninth session, iterations 1,550 /
    1,600 / 1,650): "size" 15 / 10 / 11 %, one replay 1 / 2 / 4 %, no self-imitation 36 % at
    1,650."""

    DRAWS = IMITATION_POSE_DRAWS

    def __init__(self, groups: int, capacity: int, dims: dict, action_dim: int, draw: str = "equal"):
        if draw not in self.DRAWS:
            raise ValueError(f"GroupedReplay draw {draw!r} is not valid; valid: {', '.join(self.DRAWS)}")
        self.draw = draw
        self.parts = [SuccessReplay(max(1, capacity // groups), dims, action_dim) for _ in range(groups)]

    def __len__(self):
        return sum(len(p) for p in self.parts)

    @property
    def episodes(self):
        return sum(p.episodes for p in self.parts)

    def add(self, obs: dict, actions, group: int = 0):
        self.parts[group].add(obs, actions)

    def sample(self, batch: int):
        if self.draw == "size":
            return self._sample_uniform(batch)
        full = [p for p in self.parts if len(p)]
        sizes = [batch // len(full) + (1 if j < batch % len(full) else 0) for j in range(len(full))]
        drawn = [p.sample(b) for p, b in zip(full, sizes) if b > 0]
        obs = {k: torch.cat([d[0][k] for d in drawn]) for k in drawn[0][0]}
        return obs, torch.cat([d[1] for d in drawn])

    def _sample_uniform(self, batch: int):
        """Uniform over the union of the parts' samples (with replacement): an index into the
        concatenation, mapped to (part, row)."""
        sizes = torch.tensor([len(p) for p in self.parts])
        ends = sizes.cumsum(0)
        idx = torch.randint(int(ends[-1]), (batch,))
        part = torch.bucketize(idx, ends, right=True)
        rows = idx - (ends - sizes)[part]
        obs = {k: torch.empty((batch,) + v.shape[1:], dtype=v.dtype) for k, v in self.parts[0].obs.items()}
        actions = torch.empty(batch, self.parts[0].actions.shape[1])
        for j, p in enumerate(self.parts):
            sel = part == j
            if sel.any():
                for k, buf in obs.items():
                    buf[sel] = p.obs[k][rows[sel]]
                actions[sel] = p.actions[rows[sel]]
        return obs, actions

    def state_dict(self):
        return {"parts": [p.state_dict() for p in self.parts]}

    def load_state_dict(self, d):
        for p, sd in zip(self.parts, d["parts"]):
            p.load_state_dict(sd)


def imitation_loss(mean, std, actions):
    """1/2 sum_j ((a_j - mu_j) / sigma_j)^2, averaged over the batch; sigma detached, so the
    loss moves the mean only (not the exploration noise)."""
    return (0.5 * ((actions - mean) / std.detach()) ** 2).sum(-1).mean()


__all__ = ["EpisodeTraces", "GroupedReplay", "SuccessReplay", "history_windows", "imitation_loss"]
