"""The training curricula of the fall-recovery task (`task.py`), each a small class beside the
paper's task rather than inside it. All are settings the schema marks training-only, so the
evaluation protocol runs without them. Their interface, as far as each needs it:

    reset(ids)              the task resets these envs (called at a fixed point of its draws)
    episode_end(...)        these finished episodes, with their success (TaskConfig.episode_success)
    end_rollout(...)        after each rollout: update, and return the rollout's statistics
    state_dict / load_state_dict    what a checkpoint keeps of it beyond the task's buffers

| class          | settings                                              | what it does                                  |
|----------------|-------------------------------------------------------|-----------------------------------------------|
| HelpSchedule   | force.schedule, force.adapt_*, assist_per_pose,       | the help level s of Eq. 4: the paper's time    |
|                | assist_split_below                                    | factor, or the adaptive band, one or per pose  |
| PoseCurriculum | pose, pose_curriculum                                 | which fallen pose an episode starts from       |
| RiseStarts     | rise_starts, rise_start_capacity, rise_start_draw,    | resets part-way up the training's own rises    |
|                | rise_start_mirror                                     | (rise_starts.py)                               |

Assist dropout and spread are per-episode draws of the task's reset (`assist_on`,
`assist_offset`), read by `HelpSchedule.episode_scale`.
"""
from __future__ import annotations

import numpy as np

from .config import MIRROR_POSES, POSES
from .force import AdaptiveScale, time_factor
from .rise_starts import RiseStateBank, pack, state_dim, state_mirror, unpack

RISE_RECORD_EVERY = 5    # policy steps between recorded rise states (0.1 s)
RISE_BANK_MIN = 64       # recorded states before a reset may start from one
POSE_SMOOTHING = 0.05    # per-pose success averages: the share of the way moved per update


class HelpSchedule:
    """The time factor s of Eq. 4. "time": s = clip(1 - it / t_tag) (the paper). "adaptive": one
    `AdaptiveScale` moved by the band on the rollout's statistic (force.adapt_statistic), or one
    per pose (assist_per_pose), or one until it first falls to assist_split_below and then one per
    pose, each a copy of it."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.adaptive = AdaptiveScale(cfg.force) if cfg.force.schedule == "adaptive" else None
        # assist_per_pose: one AdaptiveScale per pose (POSES order); `adaptive` then stays unused
        self.pose_adaptive = [AdaptiveScale(cfg.force) for _ in POSES] if cfg.assist_per_pose else None
        self.splits = cfg.assist_split_below is not None

    def scale(self, iteration) -> float:
        """s in force (0 when the assist is not force guidance; the per-pose mean when split)."""
        if self.cfg.assist != "guidance":
            return 0.0
        if self.pose_adaptive is not None:
            return float(np.mean(self.pose_scales(iteration)))
        if self.adaptive is not None:
            return self.adaptive.scale
        return time_factor(iteration, self.cfg.force.t_tag)

    def pose_scales(self, iteration):
        """s per pose (POSES order): the per-pose schedules', or the one s for every pose."""
        if self.pose_adaptive is not None and self.cfg.assist == "guidance":
            return np.array([a.scale for a in self.pose_adaptive])
        return np.full(len(POSES), self.scale(iteration))

    def episode_scale(self, iteration, pose_idx, assist_on, assist_offset):
        """Each env's own s: its pose's, less the assist spread's max(0, s - spread v); 0 for an
        unassisted (dropout) episode."""
        s = self.pose_scales(iteration)[pose_idx]
        if self.cfg.assist_spread > 0:
            s = np.maximum(0.0, s - self.cfg.assist_spread * assist_offset)
        return np.where(assist_on, s, 0.0)

    def end_rollout(self, stats, ep_stats_pose, frac_helped_count, first_episodes_running):
        """Move s by the band on this rollout (the first episodes, all started lying at once and
        cut short by stagger_start, say nothing of the policy: s is held until they are over).
        ep_stats_pose: per pose, (assisted episodes ended, of those successful)."""
        if first_episodes_running:
            return
        if self.pose_adaptive is not None:
            # each pose's s by the band on its own assisted episodes, smoothed in proportion to
            # their share, so each average spans as many episodes as the one schedule's: on a
            # quarter of the episodes with the full smoothing the band acts as a target of 0.4
            # (help given back 2.7x as often at a success of 0.35, simulated) and that run's help
            # came off more slowly (s 0.47 at 800 iterations against 0.30)
            total = ep_stats_pose[:, 0].sum()
            for a, (count, ok) in zip(self.pose_adaptive, ep_stats_pose):
                if count > 0:
                    a.update(ok / count, weight=count / total)
            return
        if self.adaptive is None:
            return
        statistic, ep = self.cfg.force.adapt_statistic, ep_stats_pose.sum(0)
        if statistic == "frac_above_h2":
            self.adaptive.update(stats["frac_above_h2"])
        elif statistic == "assisted_frac_above_h2":
            if frac_helped_count > 0:
                self.adaptive.update(stats["assisted_frac_above_h2"])
        elif ep[0] > 0:     # fraction of assisted episodes that succeeded
            self.adaptive.update(ep[1] / ep[0])
        below = self.cfg.assist_split_below
        if below is not None and self.adaptive.scale <= below + 1e-9:
            self.split()

    def split(self):
        """From the one s to one per pose, each a copy of it (its s, smoothed statistic, lowest s
        and so its give-back cap), run as assist_per_pose from then on."""
        state = self.adaptive.state_dict()
        self.pose_adaptive = []
        for _ in POSES:
            a = AdaptiveScale(self.cfg.force)
            a.load_state_dict(state)
            self.pose_adaptive.append(a)

    def columns(self, iteration) -> dict:
        """s per pose for progress.csv, where there is one per pose (with the split, from the
        start: the CSV's columns then do not change mid-run)."""
        if self.pose_adaptive is None and not self.splits:
            return {}
        return {f"force_scale/{p}": float(v) for p, v in zip(POSES, self.pose_scales(iteration))}

    def state_dict(self):
        d = {}
        if self.adaptive is not None:
            d["adaptive"] = self.adaptive.state_dict()
        if self.pose_adaptive is not None:
            d["pose_adaptive"] = [a.state_dict() for a in self.pose_adaptive]
        return d

    def load_state_dict(self, d):
        if self.adaptive is not None and "adaptive" in d:
            self.adaptive.load_state_dict(d["adaptive"])
        if self.splits:   # split already, or not yet
            self.pose_adaptive = [AdaptiveScale(self.cfg.force) for _ in POSES] if "pose_adaptive" in d else None
        if self.pose_adaptive is not None and "pose_adaptive" in d:
            for a, sd in zip(self.pose_adaptive, d["pose_adaptive"]):
                a.load_state_dict(sd)


class PoseCurriculum:
    """The fallen pose of each new episode: the configured one(s); with pose_curriculum, drawn
    with weight 1 - smoothed success + 0.2, so the poses the policy still fails get the samples
    and none is dropped. `success` (per pose, TaskConfig.episode_success's rule) is a task buffer
    and is checkpointed with them."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.success = np.full(len(POSES), 0.5)

    @property
    def weights(self):
        w = 1.0 - self.success + 0.2
        return w / w.sum()

    def sample(self, ids, rng) -> list[str]:
        """The poses of new episodes `ids`, drawn with `rng` (the task's, which a seeded reset replaces)."""
        c, k = self.cfg, len(ids)
        if c.pose is not None:
            allowed = [POSES.index(q) for q in c.pose.split("+")]
            if len(allowed) == 1:
                return [c.pose] * k
            w = self.weights[allowed] / self.weights[allowed].sum() if c.pose_curriculum else None
            return [POSES[i] for i in rng.choice(allowed, size=k, p=w)]
        if c.balanced_poses:
            return [POSES[i % 4] for i in ids]
        if c.pose_curriculum:
            return [POSES[i] for i in rng.choice(4, size=k, p=self.weights)]
        return [POSES[i] for i in rng.integers(0, 4, size=k)]

    def episode_end(self, poses, ok):
        """Smoothed success per pose from finished episodes (their poses, successes)."""
        for i in range(len(POSES)):
            m = poses == i
            if np.any(m):
                self.success[i] += POSE_SMOOTHING * (float(ok[m].mean()) - self.success[i])


class RiseStarts:
    """Resets part-way up the training's own rises (TaskConfig.rise_starts; rise_starts.py): the
    bank of recorded rise states, which envs started from it, and their outcomes by start height."""

    BUFFERS = ("start", "reached", "bin", "ep_stats")

    def __init__(self, cfg, n, num_joints, max_steps, success_height, joint_mirror):
        self.cfg = cfg
        self.start = np.zeros(n, dtype=bool)     # this episode began from a banked state
        self.reached = np.zeros(n, dtype=bool)   # this episode's rise is already in the bank
        self.bin = np.zeros(n, dtype=np.int64)   # a rise start's start-height bin
        self.ep_stats = np.zeros(2)              # rise-start episodes ended, of those successful
        self.bank = (RiseStateBank(n, state_dim(num_joints), max_steps // RISE_RECORD_EVERY + 1,
                                   cfg.rise_start_capacity, success_height, cfg.rise_start_draw)
                     if cfg.rise_starts > 0 else None)
        # rise_start_mirror: (row map, pose map) of each rise's mirror image
        self.mirror = ((state_mirror(joint_mirror), np.array([POSES.index(p) for p in MIRROR_POSES]))
                       if cfg.rise_start_mirror else None)

    def reset(self, task, ids):
        """Restart a rise_starts fraction of `ids` from banked states: unassisted, actuated at
        once, the origin pose kept for the per-pose logs only."""
        self.start[ids] = False
        self.reached[ids] = False
        bank = self.bank
        if bank is None:
            return
        bank.clear(ids)
        if bank.size < RISE_BANK_MIN:
            return
        use = ids[task.rng.random(len(ids)) < self.cfg.rise_starts]
        if len(use) == 0:
            return
        rows, poses, self.bin[use] = bank.draw(len(use), task.rng)
        task.backend.reset(use, **unpack(rows, task.J, task.spawn[use]))
        self.start[use] = True
        task.pose_idx[use] = poses
        task.assist_on[use] = False
        task.t[use] = task.unactuated_steps

    def record(self, task, ok_state):
        """Append every rising episode's state each RISE_RECORD_EVERY actuated steps; an episode
        that first reaches the success height puts its trace into the bank. Episodes that began
        from the bank are not recorded (their rise did not start lying)."""
        if self.bank is None:
            return
        h_succ = task.spec.success_height
        live = ok_state & ~self.start & ~self.reached & (task.t > task.unactuated_steps)
        up = np.flatnonzero(live & (task.height > h_succ))
        if len(up):
            self.bank.commit(up, task.pose_idx[up], self.mirror)
            self.reached[up] = True
        rec = np.flatnonzero(live & (task.height <= h_succ)
                             & ((task.t - task.unactuated_steps) % RISE_RECORD_EVERY == 1))
        if len(rec):
            self.bank.record(rec, pack(task.state, rec, task.spawn[rec]))

    def episode_end(self, ids, rise, ok):
        """Finished episodes `ids`; `rise` marks those that began from the bank."""
        self.ep_stats += (rise.sum(), (rise & ok).sum())
        if np.any(rise):
            self.bank.record_outcome(self.bin[ids[rise]], ok[rise])

    def end_rollout(self) -> dict:
        stats = {}
        if self.ep_stats[0] > 0:   # episodes that began from a recorded rise state
            stats["rise_start_episode_success"] = float(self.ep_stats[1] / self.ep_stats[0])
        if self.bank is not None:
            stats["rise_bank/states"] = self.bank.size
            stats["rise_bank/rises"] = self.bank.rises
            # decayed success of rise starts by start height (the frontier draw's p per bin)
            edges = self.bank.bin_edges
            stats.update({f"rise_start_success/h{edges[b]:.2f}": float(p)
                          for b, p in enumerate(self.bank.bin_success())})
        self.ep_stats[:] = 0.0
        return stats


class EpisodeStatistics:
    """The rollout's training statistics that the help schedule and the logs read: over
    actuated env-steps, the fractions above h1 and h2 and the mean force (all envs, and h2 over
    the assisted ones); over finished episodes, per pose the assisted ones and their successes,
    and the unassisted (dropout) ones. Rise starts count in neither (they say nothing of the rise
    from lying)."""

    BUFFERS = ("steps", "helped", "pose", "off", "off_pose")

    def __init__(self):
        self.steps = np.zeros(4)     # sum(h > h1), sum(h > h2), sum |F|, count
        self.helped = np.zeros(2)    # the assisted envs' sum(h > h2), count
        self.pose = np.zeros((len(POSES), 2))   # per pose: assisted episodes ended, of those successful
        self.off = np.zeros(2)       # the same for the unassisted (dropout) episodes, all poses
        self.off_pose = np.zeros((len(POSES), 2))   # and per pose: when each pose first rises unaided

    def step(self, actuated, height, force, assist_on, h1, h2):
        self.steps += (np.sum(actuated & (height > h1)), np.sum(actuated & (height > h2)),
                       np.linalg.norm(force[actuated], axis=-1).sum(), np.sum(actuated))
        helped = actuated & assist_on
        self.helped += (np.sum(helped & (height > h2)), np.sum(helped))

    def episode_end(self, poses, helped, rise, ok):
        off = ~helped & ~rise
        self.off += (off.sum(), (off & ok).sum())
        np.add.at(self.off_pose, poses[off], np.stack([np.ones(int(off.sum())), ok[off]], -1))
        np.add.at(self.pose, poses[helped], np.stack([np.ones(int(helped.sum())), ok[helped]], -1))

    def summary(self) -> dict:
        s1, s2, fsum, cnt = self.steps
        cnt = max(cnt, 1)
        hs, hc = self.helped   # NaN when no assisted env-step was actuated (the CSV keeps the column)
        return {"frac_above_h1": s1 / cnt, "frac_above_h2": s2 / cnt, "mean_force": fsum / cnt,
                "assisted_frac_above_h2": float(hs / hc) if hc > 0 else float("nan")}

    def episode_summary(self) -> dict:
        out, ep = {}, self.pose.sum(0)
        if ep[0] > 0:
            out["assisted_episode_success"] = float(ep[1] / ep[0])
        if self.off[0] > 0:   # the training policy's unassisted success (assist dropout)
            out["unassisted_episode_success"] = float(self.off[1] / self.off[0])
        # NaN where none of the pose ended (the CSV keeps the column)
        for p, (n, k), (na, ka) in zip(POSES, self.off_pose, self.pose):
            out[f"unassisted_success/{p}"] = float(k / n) if n > 0 else float("nan")
            out[f"assisted_success/{p}"] = float(ka / na) if na > 0 else float("nan")
        return out

    def clear(self):
        for name in self.BUFFERS:
            getattr(self, name)[...] = 0.0
