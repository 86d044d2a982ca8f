"""Self-imitation (learn/imitation.py): traces, the episodes kept, the loss, exact resume."""
import dataclasses

import numpy as np
import pytest
import torch

import baselines
from ftsr_bench import checkpoint
from ftsr_bench.learn.config import PPOConfig
from ftsr_bench.learn.imitation import GroupedReplay, SuccessReplay, history_windows


def _learner(num_envs=8, seed=0, **ppo):
    from ftsr_bench.train import build, configs_for
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", num_envs, 10, seed)
    ppo_cfg = dataclasses.replace(ppo_cfg, num_steps=8, imitation_coef=1.0, **ppo)
    return build(m, task_cfg, ppo_cfg, seed)


def test_rebuilt_histories_are_the_tasks_and_traces_hold_the_rollout():
    """The student history rebuilt from a trace's policy observations equals the history group
    the task fed the learner, step by step; the traced actions are the rollout's."""
    env, a = _learner()
    b = a.collect()
    done = b["dones"].bool().any(0)
    assert (~done).sum() >= 4            # most envs ran the whole rollout in one episode
    H = a.history_len
    assert H == 5
    for i in np.flatnonzero(~done.numpy()):
        obs, actions, height = a.traces.take(int(i))
        assert len(actions) == 8
        assert torch.equal(actions, b["actions"][:, i])
        assert torch.equal(history_windows(obs["policy"], H), b["obs"]["history"][:, i])
        assert torch.equal(obs["teacher"], b["obs"]["teacher"][:, i])


def test_only_unassisted_successes_are_kept_from_the_unactuated_window_to_the_tail():
    env, a = _learner(imitation_tail=3)
    a.traces.clear(torch.arange(a.num_envs))
    L, u = 60, a.task.unactuated_steps
    rise = torch.linspace(0.1, 0.8, L)            # first above 0.65 m at step `cross`
    cross = int(torch.nonzero(rise > a.task.spec.success_height)[0])
    assert u < cross < L - 3
    for t in range(L):
        obs = {k: torch.full((a.num_envs, d), float(t)) for k, d in a.dims.items()}
        a.traces.record(obs, torch.full((a.num_envs, a.action_dim), float(t)), rise[t].expand(a.num_envs))
    info = {"final_height": np.array([0.7, 0.7, 0.2, 0.7, 0.7]), "final_assist_scale": np.array([0.0, 0.3, 0.0, 0.0, 0.0]),
            "final_first_episode": np.array([False, False, False, True, False]),
            "final_success": np.array([True, True, False, True, False])}
    a._on_episode_end(info, np.array([0, 1, 2, 3, 4]))
    # env 0 only: env 1 had help, env 2 ended lying, env 3 was a staggered first episode, env 4
    # ended up but was no success by the task's rule (with rose_and_held: it fell in between)
    assert a.replay.episodes == 1 and len(a.replay) == cross + 1 + 3 - u
    assert torch.equal(a.replay.actions[:len(a.replay), 0], torch.arange(u, cross + 4, dtype=torch.float32))
    assert torch.equal(a.traces.length[:5], torch.zeros(5, dtype=torch.long))
    assert int(a.traces.length[5]) == L
    # help at or below the max scale counts
    env, c = _learner(imitation_max_scale=0.3)
    for t in range(L):
        c.traces.record({k: torch.zeros(c.num_envs, d) for k, d in c.dims.items()},
                        torch.zeros(c.num_envs, c.action_dim), rise[t].expand(c.num_envs))
    c._on_episode_end(info, np.array([0, 1, 2, 3, 4]))
    assert c.replay.episodes == 2


def test_replay_is_a_fifo_of_its_capacity():
    r = SuccessReplay(10, {"policy": 2}, 1)
    for n in (4, 4, 4):
        k = r.episodes
        r.add({"policy": torch.full((n, 2), float(k)), "is_student": torch.zeros(n, dtype=torch.bool)},
              torch.full((n, 1), float(k)))
    assert len(r) == 10 and r.head == 2
    assert sorted(r.actions[:, 0].tolist()) == [0.0] * 2 + [1.0] * 4 + [2.0] * 4   # the oldest two overwritten


def test_per_pose_replay_keeps_each_poses_rises_apart_and_draws_them_equally():
    """imitation_per_pose: a kept episode goes to its pose's FIFO (capacity / 4); a batch takes
    equal shares from the FIFOs that hold samples, however unequal their sizes."""
    r = GroupedReplay(4, 40, {"policy": 2}, 1)
    add = lambda g, n: r.add({"policy": torch.zeros(n, 2), "is_student": torch.zeros(n, dtype=torch.bool)},  # noqa: E731
                             torch.full((n, 1), float(g)), group=g)
    for _ in range(5):
        add(0, 8)                       # front: 40 samples offered, its FIFO holds 10
    add(1, 2)                           # back: 2 samples
    assert len(r) == 12 and r.episodes == 6 and [len(p) for p in r.parts] == [10, 2, 0, 0]
    _, a = r.sample(1000)
    assert a.shape == (1000, 1) and (a == 0).sum() == 500 and (a == 1).sum() == 500
    q = GroupedReplay(4, 40, {"policy": 2}, 1)
    q.load_state_dict(r.state_dict())
    assert [len(p) for p in q.parts] == [10, 2, 0, 0] and q.episodes == 6
    # draw="size": uniform over the 12 stored samples (10 front, 2 back), rows the parts' own
    u = GroupedReplay(4, 40, {"policy": 2}, 1, draw="size")
    u.load_state_dict(r.state_dict())
    torch.manual_seed(0)
    obs, a = u.sample(6000)
    assert a.shape == (6000, 1) and obs["policy"].shape == (6000, 2) and obs["is_student"].dtype == torch.bool
    assert abs(float((a == 1).float().mean()) - 2 / 12) < 0.02 and set(a.unique().tolist()) == {0.0, 1.0}
    with pytest.raises(ValueError, match="draw 'pose'.*valid: equal, size"):
        GroupedReplay(4, 40, {"policy": 2}, 1, draw="pose")
    # the learner routes kept episodes by the task's final_pose
    env, c = _learner(imitation_per_pose=True)
    rise = torch.linspace(0.1, 0.8, 60)
    for t in range(60):
        c.traces.record({k: torch.zeros(c.num_envs, d) for k, d in c.dims.items()},
                        torch.zeros(c.num_envs, c.action_dim), rise[t].expand(c.num_envs))
    info = {"final_height": np.full(3, 0.7), "final_assist_scale": np.zeros(3), "final_success": np.ones(3, bool),
            "final_first_episode": np.zeros(3, dtype=bool), "final_pose": np.array([1, 1, 3])}
    c._on_episode_end(info, np.array([0, 1, 2]))
    assert [p.episodes for p in c.replay.parts] == [0, 2, 0, 1]


def test_imitation_pulls_the_mean_toward_the_replayed_actions():
    """One update with replayed actions at the policy mean + 0.5 moves the mean on those
    observations by a clear part of the way; without the loss it moves by hundredths."""
    moved = {}
    for coef in (1.0, 0.0):
        env, a = _learner(seed=2, imitation_min_samples=1)
        b = a.collect()
        obs = {k: b["obs"][k][:, :4].flatten(0, 1) for k in ("policy", "teacher", "history", "is_student")}
        with torch.no_grad():
            before = a.policy.act_mean(a.policy.prepare(obs))
        a.replay.add(obs, before + 0.5)
        a.cfg = dataclasses.replace(a.cfg, imitation_coef=coef)
        a.compute_advantages(b)
        stats = a.update(b)
        with torch.no_grad():
            moved[coef] = float((a.policy.act_mean(a.policy.prepare(obs)) - before).mean())
        assert (stats.get("loss/auxiliary", 0.0) > 0) == (coef > 0)
    assert moved[1.0] > 0.1 and abs(moved[0.0]) < 0.05, moved


def test_resume_with_imitation_is_bit_exact(tmp_path):
    from ftsr_bench.train import build, restore, save_checkpoint
    env, a = _learner(seed=3, imitation_min_samples=1)
    a.iterate()
    b0 = a.collect()   # some samples in the replay, so the loss acts in the next update
    obs = {k: b0["obs"][k][:, :2].flatten(0, 1) for k in ("policy", "teacher", "history", "is_student")}
    a.replay.add(obs, b0["actions"][:, :2].flatten(0, 1))
    m = baselines.get("ftsr_paper")
    save_checkpoint(a, m, env.cfg, a.cfg, tmp_path / "c.pt")
    s1 = a.iterate()
    w1 = {k: v.clone() for k, v in a.policy.state_dict().items()}
    d, task_cfg, ppo_cfg = checkpoint.load(tmp_path / "c.pt")
    env2, b = build(m, task_cfg, ppo_cfg, 99)
    restore(env2, b, d)
    s2 = b.iterate()
    assert s1["loss/auxiliary"] > 0 and s1["loss/auxiliary"] == s2["loss/auxiliary"]
    for k, v in b.policy.state_dict().items():
        assert torch.equal(v, w1[k]), k
    assert torch.equal(a.traces.length, b.traces.length)


def test_episode_ends_reach_the_learner_with_the_tasks_results():
    """The env passes every per-episode result of the task through to the learner, so that
    self-imitation can pick the episodes that succeeded by the task's rule (it once got no
    final_success and failed at the first episode end of any run with it on)."""
    from ftsr_bench.train import build, configs_for
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 4, 10, 0)
    task_cfg = dataclasses.replace(task_cfg, episode_s=1.0, stagger_start=False)
    env, a = build(m, task_cfg, dataclasses.replace(ppo_cfg, num_steps=60, imitation_coef=1.0), 0)
    seen = []
    a._on_episode_end = lambda info, ids, f=a._on_episode_end: (seen.append((info, ids)), f(info, ids))
    a.collect()
    assert seen, "no episode ended"
    info, ids = seen[0]
    task_keys = {"final_height", "final_success", "final_assist_scale", "final_first_episode",
                 "final_pose", "final_rise_start", "final_ids"}
    assert task_keys <= set(info)
    assert np.array_equal(info["final_success"], env.task.episode_succeeded(ids, info["final_height"]))


def test_imitation_config_is_validated():
    for bad in (dict(imitation_coef=-1.0), dict(imitation_max_scale=1.5), dict(imitation_batch=0)):
        with pytest.raises(ValueError, match="imitation"):
            PPOConfig(**bad)
