"""Rise-state starts (`TaskConfig.rise_starts`, `rise_starts.py`): a recorded state restarts as
it was on both backends, the bank holds the rises of episodes that reached the success height,
and an episode begun from it is unassisted, actuated at once and kept out of the statistics of
rises from lying."""
import dataclasses

import numpy as np
import pytest

from ftsr_bench.config import TaskConfig
from ftsr_bench.evaluate import eval_config
from ftsr_bench.rise_starts import RiseStateBank, pack, state_dim, state_mirror, unpack
from ftsr_bench.curricula import RISE_BANK_MIN
from ftsr_bench.task import FallRecoveryTask

FIELDS = ("base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel", "base_quat")


@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_a_packed_state_restarts_as_recorded_on_another_tile(backend):
    task = FallRecoveryTask(TaskConfig(num_envs=2, backend=backend, randomize=False, seed=3))
    rng = np.random.default_rng(0)
    for _ in range(40):   # past the unactuated window, assisted, moving
        task.step(rng.uniform(-1, 1, size=(2, task.J)))
    s = task.backend.state()
    assert np.abs(s.joint_vel[0]).max() > 0.1 and np.abs(s.base_lin_vel[0]).max() > 0.01
    row = pack(s, np.array([0]), task.spawn[[0]])
    task.backend.reset(np.array([1]), **unpack(row, task.J, task.spawn[[1]]))
    r = task.backend.state()
    for f in FIELDS:
        np.testing.assert_allclose(getattr(r, f)[1], getattr(s, f)[0], atol=1e-6, err_msg=f)
    np.testing.assert_allclose(r.base_pos[1] - task.spawn[1], s.base_pos[0] - task.spawn[0], atol=1e-6)
    assert not np.allclose(task.spawn[0], task.spawn[1])
    # and it moves on as the original: the same targets for 10 steps (no DR, flat ground)
    a = rng.uniform(-1, 1, size=task.J)
    for _ in range(10):
        task.backend.step(np.tile(task.q0 + task.scale * a, (2, 1)), np.zeros((2, 2)), None, substeps=4)
    e = task.backend.state()
    np.testing.assert_allclose(e.joint_pos[1], e.joint_pos[0], atol=2e-3)
    np.testing.assert_allclose(e.base_pos[1] - task.spawn[1], e.base_pos[0] - task.spawn[0], atol=2e-3)


def test_a_mirrored_state_moves_as_the_mirror_image():
    # the bank's mirrored rises (rise_start_mirror) are rises of the simulator: a mirrored state
    # driven by mirrored targets stays the mirror image of the original
    task = FallRecoveryTask(TaskConfig(num_envs=2, randomize=False, seed=4, pose="right"))
    rng = np.random.default_rng(2)
    for _ in range(40):
        task.step(rng.uniform(-1, 1, size=(2, task.J)))
    m = state_mirror(task.joint_mirror)
    row = pack(task.backend.state(), np.array([0]), task.spawn[[0]])
    assert np.abs(row[0, 1]) > 1e-3 and np.abs(row[0, 4]) + np.abs(row[0, 6]) > 1e-2   # not symmetric already
    task.backend.reset(np.array([1]), **unpack(m(row), task.J, task.spawn[[1]]))
    for _ in range(10):
        q = task.q0 + task.scale * rng.uniform(-1, 1, size=task.J)
        task.backend.step(np.stack([q, task.joint_mirror(q)]), np.zeros((2, 2)), None, substeps=4)
    e = task.backend.state()
    rows = pack(e, np.array([0, 1]), task.spawn)
    np.testing.assert_allclose(rows[1], m(rows[[0]])[0], atol=1e-5)   # measured: 4e-8
    assert np.abs(rows[1] - rows[0]).max() > 0.5
    # and the bank takes both: the rise from the right pose and its mirror from the left
    bank = RiseStateBank(1, state_dim(task.J), 4, 10)
    bank.record(np.array([0]), row)
    bank.commit(np.array([0]), np.array([3]), (m, np.array([0, 1, 3, 2])))
    assert bank.size == 2 and bank.rises == 1 and bank.bank_pose[:2].tolist() == [3, 2]
    np.testing.assert_array_equal(bank.bank[1], m(row)[0])


def test_bank_is_a_fifo_of_whole_traces():
    bank = RiseStateBank(num_envs=3, dim=3, trace_len=4, capacity=5)
    for t in range(6):   # env 0 records 6 states into a trace of 4: its first 4 are kept
        bank.record(np.array([0, 1]), np.array([[t, 0.0, 0.1], [10 + t, 1.0, 0.1]]))
    assert bank.trace_len.tolist() == [4, 4, 0]
    bank.commit(np.array([0]), np.array([2]))
    assert bank.size == 4 and bank.rises == 1 and bank.trace_len[0] == 0
    assert bank.bank[:4, 0].tolist() == [0, 1, 2, 3] and bank.bank_pose[:4].tolist() == [2] * 4
    bank.commit(np.array([1, 2]), np.array([1, 3]))   # env 2 has no trace: nothing, no rise
    assert bank.size == 5 and bank.rises == 2
    assert bank.bank[:, 0].tolist() == [11, 12, 13, 3, 10]   # the oldest overwritten first
    rows, poses, bins = bank.draw(200, np.random.default_rng(0))
    assert set(rows[:, 0].tolist()) == {11, 12, 13, 3, 10}
    assert all((p == 2) == (r == 3) for p, r in zip(poses, rows[:, 0]))
    assert (bins == 0).all()   # 0.1 m is in the lowest of the bins from 0 to 0.65 m


def test_frontier_draw_goes_to_the_heights_the_policy_half_masters():
    bank = RiseStateBank(num_envs=1, dim=3, trace_len=400, capacity=400, top_height=0.6, draw="frontier")
    # 100 states in each of bins 0, 2, 4 (0.05, 0.25, 0.45 m: bins of 0.1 m), none in the others
    heights = np.repeat([0.05, 0.25, 0.45], 100)
    for i, h in enumerate(heights):   # one state per call, as the task records them
        bank.record(np.array([0]), np.array([[i, 0.0, h]]))
    bank.commit(np.array([0]), np.array([1]))
    rng = np.random.default_rng(1)
    _, _, bins = bank.draw(6000, rng)
    # nothing known yet: every filled bin has p = 0.5, so the bins are drawn alike
    assert set(bins.tolist()) == {0, 2, 4}
    assert np.allclose(np.bincount(bins, minlength=6)[[0, 2, 4]] / 6000, 1 / 3, atol=0.03)
    # bin 0 never gets up, bin 2 half the time, bin 4 always (200 episodes each)
    bank.record_outcome(np.repeat([0, 2, 4], 200), np.concatenate([np.zeros(200), np.arange(200) % 2, np.ones(200)]))
    p = bank.bin_success()
    assert bank.bin_outcomes[[0, 2, 4]].tolist() == [[200, 0], [200, 100], [200, 200]]
    assert np.isclose(p[0], 0.5 / 201) and np.isclose(p[2], 0.5) and np.isclose(p[4], 200.5 / 201)
    assert p[1] == 0.5   # never drawn
    _, _, bins = bank.draw(6000, rng)
    share = np.bincount(bins, minlength=6) / 6000
    w0, w4 = max(4 * p[0] * (1 - p[0]), 0.05), max(4 * p[4] * (1 - p[4]), 0.05)
    w2 = 4 * p[2] * (1 - p[2])
    expect = np.array([w0, w2, w4]) / (w0 + w2 + w4)   # ~0.05 / 0.9 / 0.05
    assert np.allclose(share[[0, 2, 4]], expect, atol=0.02) and share[[1, 3, 5]].sum() == 0
    assert share[2] > 0.85
    # a later batch: the old counts decay by 0.98 per new episode of the bin
    bank.record_outcome(np.zeros(50, dtype=np.int64), np.ones(50))
    assert np.allclose(bank.bin_outcomes[0], [200 * 0.98 ** 50 + 50, 50])
    assert bank.bin_outcomes[2].tolist() == [200, 100]
    # an unknown draw is refused, naming the choices
    with pytest.raises(ValueError, match="'middle'.*uniform, frontier$"):
        RiseStateBank(1, 3, 4, 4, draw="middle")


def test_rises_fill_the_bank_and_rise_starts_are_unassisted_and_kept_apart():
    # Eq. 4 at s = 1 lifts a robot doing nothing above the success height within ~1 s
    cfg = TaskConfig(num_envs=32, seed=0, episode_s=6, rise_starts=0.5, rise_start_capacity=2000)
    task = FallRecoveryTask(cfg)
    sp = task.spec
    seen_start, rise_ends, lying_ends = 0, 0, 0
    for k in range(600):
        fresh = task.rise_start.copy()
        _, _, _, _, info = task.step(np.zeros((32, task.J)))
        # every rise-start episode is unassisted and actuated from its first step
        assert np.all(task.force[task.rise_start] == 0) and np.all(task.torque[task.rise_start] == 0)
        started = task.rise_start & (task.t == task.unactuated_steps)
        seen_start += int(started.sum())
        if "final_ids" in info:
            rise = info["final_rise_start"]
            np.testing.assert_array_equal(rise, fresh[info["final_ids"]])
            rise_ends += int(rise.sum())
            lying_ends += int((~rise).sum())
        if k % 24 == 23:
            stats = task.end_rollout()
    assert task.rise_bank.rises >= 32            # every env rose at least once
    assert task.rise_bank.size >= RISE_BANK_MIN
    z = task.rise_bank.bank[:task.rise_bank.size, 2]  # flat ground: the stored z is the height
    assert z.min() > 0.0 and z.max() <= sp.success_height
    assert seen_start > 0 and rise_ends > 0 and lying_ends > 0
    # a rise start is drawn with probability 0.5 once the bank has states
    frac = rise_ends / (rise_ends + lying_ends)
    assert 0.2 < frac < 0.6, frac
    assert "rise_bank/states" in stats
    # the evaluation protocol never starts from the bank
    assert eval_config(cfg, "mujoco", "flat", 8, 0).rise_starts == 0.0


def test_rise_start_episodes_stay_out_of_the_pose_and_unassisted_statistics():
    task = FallRecoveryTask(TaskConfig(num_envs=8, seed=1, episode_s=2, rise_starts=1.0, assist="none"))
    dim = state_dim(task.J)
    assert task.rise_bank.trace.shape[2] == dim
    # fill the bank by hand with standing states: every reset now starts standing (and, doing
    # nothing, the wheeled robot topples within ~1 s)
    st = task.backend.state()
    row = pack(st, np.array([0]), task.spawn[[0]])[0]
    row[0:3] = (0.0, 0.0, task.spec.nominal_height + 0.02)
    row[3:7] = (1.0, 0.0, 0.0, 0.0)
    row[7:7 + task.J] = task.q0
    row[7 + task.J:] = 0.0
    task.rise_bank.bank[:RISE_BANK_MIN] = row
    task.rise_bank.counters[0] = RISE_BANK_MIN
    ended, ok = 0, 0
    for k in range(350):   # 2 s episodes: the first from lying, then two or more from the bank
        _, _, _, _, info = task.step(np.zeros((8, task.J)))
        if k == 100:   # one step after the first episodes ended: every env standing, from the bank
            heights = task.height.copy()
            before = task.pose_success.copy()
            task.end_rollout()
        if "final_ids" in info and k > 100:
            rise = info["final_rise_start"]
            ended += int(rise.sum())
            ok += int((rise & (info["final_height"] > task.spec.success_height)).sum())
    assert ended >= 8 and task.rise_start.all()
    assert heights.min() > task.spec.success_height
    stats = task.end_rollout()
    assert stats["rise_start_episode_success"] == ok / ended
    # none of it reached the pose curriculum or the unassisted (dropout) success
    np.testing.assert_array_equal(task.pose_success, before)
    # every rise start began above the bins' top (standing): its outcome went to the top bin
    out = task.rise_bank.bin_outcomes
    assert (out[:-1] == 0).all() and ended <= out[-1, 0] + 8 and out[-1, 0] > 0
    assert stats[f"rise_start_success/h{task.rise_bank.bin_edges[-2]:.2f}"] == task.rise_bank.bin_success()[-1]
    assert "unassisted_episode_success" not in stats and "assisted_episode_success" not in stats


def test_exact_resume_keeps_the_bank():
    cfg = TaskConfig(num_envs=16, seed=2, episode_s=3, rise_starts=0.5, randomize=False)
    a = FallRecoveryTask(cfg)
    rng = np.random.default_rng(1)
    acts = rng.uniform(-0.5, 0.5, size=(260, 16, a.J))
    for k in range(200):
        a.step(acts[k])
    assert a.rise_bank.size >= RISE_BANK_MIN
    saved = a.full_state()
    b = FallRecoveryTask(cfg)
    b.load_full_state(saved)
    np.testing.assert_array_equal(b.rise_bank.bank, a.rise_bank.bank)
    for k in range(200, 260):
        a.step(acts[k])
        b.step(acts[k])
    np.testing.assert_array_equal(b.rise_start, a.rise_start)
    np.testing.assert_allclose(b.height, a.height, atol=1e-9)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="rise_starts 1.5 is not valid"):
        TaskConfig(rise_starts=1.5)
    with pytest.raises(ValueError, match="terrain 'mixed' is not valid; valid choices: flat"):
        TaskConfig(rise_starts=0.3, terrain="mixed")
    with pytest.raises(ValueError, match="rise_start_capacity 0"):
        TaskConfig(rise_starts=0.3, rise_start_capacity=0)
    assert dataclasses.replace(TaskConfig(), rise_starts=0.0).rise_starts == 0.0
