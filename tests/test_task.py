import dataclasses
import io

import numpy as np
import pytest
import torch

import ftsr_bench
from ftsr_bench.config import POSES, TaskConfig
from ftsr_bench.evaluate import eval_config
from ftsr_bench.force import ForceGuidanceConfig
from ftsr_bench.task import FallRecoveryTask


def reloaded(task, cfg):
    """A new task of `cfg` with `task`'s state_dict, through torch.save and a weights-only load (as
    a checkpoint: numpy scalars in the state would make that load refuse it)."""
    buf = io.BytesIO()
    torch.save(task.state_dict(), buf)
    buf.seek(0)
    v = FallRecoveryTask(cfg)
    v.load_state_dict(torch.load(buf, weights_only=True))
    return v


def test_vector_env_spaces_and_determinism():
    def rollout(seed):
        env = ftsr_bench.make_env(num_envs=4, seed=seed, terrain="mixed")
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(100):
            obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, size=(4, 8)).astype(np.float32))
            assert env.observation_space.contains(obs)
            for k in ("terms", "costs", "stage"):
                assert k in info
            out.append(obs)
            out.append(rew)
        return np.concatenate([np.ravel(o) for o in out])
    a, b = rollout(7), rollout(7)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, rollout(8))


def test_observation_sizes_and_history():
    t = FallRecoveryTask(TaskConfig(num_envs=3, randomize=False))
    assert t.obs_dim == 31 and t.teacher_dim == 26 and t.critic_dim == 191
    h = t.obs["history"].reshape(3, 5, 31)
    assert np.all(h[:, :4] == 0) and np.allclose(h[:, 4], t.obs["policy"])   # zeroed at reset
    prev = t.obs["policy"].copy()
    obs, *_ = t.step(np.zeros((3, 8)))
    h = obs["history"].reshape(3, 5, 31)
    assert np.allclose(h[:, 3], prev) and np.allclose(h[:, 4], obs["policy"])  # one frame per step
    assert np.all(h[:, :3] == 0)
    # projected gravity slot: lying on the back -> body x axis points up: g_body ~ (+1, 0, 0)?
    g = obs["policy"][:, 3:6]
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0)


def test_unactuated_window_and_lying_termination():
    cfg = TaskConfig(num_envs=2, randomize=False, pose="back", idle_s=1.0, episode_s=5.0)
    t = FallRecoveryTask(cfg)
    for k in range(30):
        obs, r, term, trunc, info = t.step(np.full((2, 8), 3.0))
        assert np.all(t.action == 0.0)                  # zero action in the first 0.6 s
        assert np.all(info["force"] == 0.0)             # no assist in the window
    obs, r, term, trunc, info = t.step(np.zeros((2, 8)))
    assert np.any(info["force"][:, 2] > 0)              # assist starts after the window
    t = FallRecoveryTask(dataclasses.replace(cfg, assist="none"))
    ended = None
    for k in range(150):
        obs, r, term, trunc, info = t.step(np.zeros((2, 8)))
        if term.any():
            ended = k
            assert not trunc.any()                       # termination, not time-out
            assert np.all(info["terms"]["termination"][term] < 0)
            break
    assert ended is not None and ended >= 50 - 1   # lying idle for more than idle_s = 1 s ends it


def test_time_out_is_truncation():
    t = FallRecoveryTask(TaskConfig(num_envs=2, randomize=False, episode_s=1.0, assist="none"))
    for k in range(50):
        obs, r, term, trunc, info = t.step(np.zeros((2, 8)))
    assert trunc.all() and not term.any()
    assert "final_obs" in info and info["final_obs"]["history"].shape == (2, 155)
    assert np.all(t.t == 0)     # reset inside the step


def test_stagger_start_desynchronizes_first_episodes():
    cfg = TaskConfig(num_envs=32, randomize=False, episode_s=1.0, assist="none")
    assert np.all(FallRecoveryTask(cfg).t == 0)                   # evaluation: all start together
    t = FallRecoveryTask(dataclasses.replace(cfg, stagger_start=True))
    start = t.t.copy()
    assert start.min() >= 0 and start.max() < 50 and len(np.unique(start)) > 10
    ends = np.zeros(32, dtype=np.int64)
    for k in range(50):
        _, _, _, trunc, _ = t.step(np.zeros((32, 8)))
        ends[trunc & (ends == 0)] = k + 1
    assert np.array_equal(ends, 50 - start)                      # each first episode is cut short
    assert np.array_equal(t.t, start)                            # then full-length episodes, still apart


def test_scripted_assist_lifts_robot():
    """Zero actions: with s = 1 the assist alone lifts the supine robot >= 0.15 m above where
    it rests with s = 0; with s = 0 it stays down."""
    heights = {}
    for name, iteration in (("assist", 0), ("none", 10 ** 6)):
        cfg = TaskConfig(num_envs=4, randomize=False, pose="back")
        t = FallRecoveryTask(cfg)
        t.iteration = iteration
        t.schedule.stage = 1          # h_cmd = h2 = 0.6 m (stage 0's 0.4 m floats it ~0.14 m up)
        for _ in range(150):
            t.step(np.zeros((4, 8)))
        heights[name] = t.height.copy()
    assert np.all(heights["none"] < 0.3)
    assert np.all(heights["assist"] - heights["none"] >= 0.15), heights


def test_assist_wrench_is_observed_by_the_teacher_or_by_the_critic_only():
    """The applied wrench (Eq. 4 over F_max, T_max) sits in x_t's last six slots by default;
    with assist_observed="critic" those slots are zero and s_t ends with it instead."""
    obs = {}
    for who in ("teacher", "critic"):
        t = FallRecoveryTask(TaskConfig(num_envs=4, randomize=False, pose="back", assist_observed=who))
        t.schedule.stage = 1
        for _ in range(40):        # past the 0.6 s unactuated window: the assist is on
            o, *_ = t.step(np.zeros((4, 8)))
        wrench = np.concatenate([t.force / t.cfg.force.f_max, t.torque / t.cfg.force.t_max], -1)
        assert np.all(wrench[:, 2] > 0.5)              # lifting a robot on its back
        obs[who] = (o, wrench, t.critic_dim)
    o, wrench, dim = obs["teacher"]
    assert dim == 191 and np.allclose(o["teacher"][:, -6:], wrench)
    o, wrench, dim = obs["critic"]
    assert dim == 197 and o["critic"].shape == (4, 197)
    assert np.all(o["teacher"][:, -6:] == 0) and np.allclose(o["critic"][:, -6:], wrench)
    with pytest.raises(ValueError, match="assist_observed 'actor'.*teacher, critic"):
        TaskConfig(assist_observed="actor")


def test_parallel_api():
    from pettingzoo.test import parallel_api_test
    env = ftsr_bench.make_parallel_env(num_envs=8, episode_s=1.0)
    assert env.possible_agents[:6] == [f"teacher_{i}" for i in range(6)]
    assert env.possible_agents[6:] == ["student_0", "student_1"]
    assert env.observation_space("teacher_0").shape == (31 + 26,)
    assert env.observation_space("student_1").shape == (155,)
    parallel_api_test(env, num_cycles=120)


def test_bad_config():
    with pytest.raises(ValueError, match="valid choices: front, back, left, right"):
        TaskConfig(pose="sideways")
    with pytest.raises(ValueError, match="valid choices"):
        TaskConfig(terrain="ice")
    with pytest.raises(ValueError, match="1..65536"):
        dataclasses.replace(TaskConfig(), num_envs=0)
    with pytest.raises(ValueError, match="initial_stage 3 is not valid; valid choices: 0, 1, 2"):
        TaskConfig(initial_stage=3)
    # counts and seeds are whole numbers (2.5 envs was an IndexError in the reset; seed -1 numpy's
    # nameless "expected non-negative integer")
    with pytest.raises(ValueError, match=r"num_envs 2.5 is not valid; valid choices: an integer 1..65536"):
        TaskConfig(num_envs=2.5)
    with pytest.raises(ValueError, match="seed -1 is not valid; valid choices: an integer >= 0"):
        TaskConfig(seed=-1)
    with pytest.raises(ValueError, match="history True is not valid"):
        TaskConfig(history=True)
    numpy_ints = TaskConfig(num_envs=np.int64(4), seed=np.int32(3))   # numpy integers are integers,
    assert type(numpy_ints.num_envs) is int and type(numpy_ints.seed) is int   # kept as Python ones (JSON)
    with pytest.raises(ValueError, match="backend 'pybullet' is not valid for robot 'g1_23dof'; valid choices: mujoco"):
        TaskConfig(robot="g1_23dof", backend="pybullet")


def test_g1_is_refused_in_pybullet_because_its_joints_shake_there():
    """Why the task refuses G1 in PyBullet: held in the default pose by HoST's PD gains in the
    air (0.5 s of free fall from 2 m), MuJoCo's G1 joints stay still; PyBullet's (no joint
    armature) shake. Measured on the backends directly, as the consistency checks do."""
    import backends
    import robots
    g1 = robots.get("g1_23dof")
    peak = {}
    for name in ("mujoco", "pybullet"):
        be = backends.make(name, g1, "flat", 1, **({"num_workers": 1} if name == "pybullet" else {}))
        try:
            be.reset([0], np.array([[0, 0, 2.0]]), np.array([[1.0, 0, 0, 0]]), np.array([g1.default_joint_pos]))
            q, w = np.array([g1.default_joint_pos]), np.zeros((1, 0))
            peak[name] = 0.0
            for _ in range(25):
                be.step(q, w)
                peak[name] = max(peak[name], float(np.abs(be.state().joint_vel).max()))
        finally:
            be.close()
    assert peak["mujoco"] < 1.0, peak     # rad/s
    assert peak["pybullet"] > 5.0, peak


def test_make_env_render_mode():
    """The vector env's declared render mode is accepted (make_env used to pass it on to
    TaskConfig, a TypeError) and anything else is refused by name."""
    env = ftsr_bench.make_env(num_envs=2, render_mode="rgb_array")
    try:
        assert env.render_mode == "rgb_array"
        frame = env.render()
        assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 1
    finally:
        env.close()
    with pytest.raises(ValueError, match="render_mode 'human' is not valid; valid choices: None, rgb_array"):
        ftsr_bench.make_env(num_envs=2, render_mode="human")
    par = ftsr_bench.make_parallel_env(num_envs=8, render_mode="rgb_array")
    try:
        assert par.render_mode == "rgb_array" and par.render().shape == (480, 640, 3)
    finally:
        par.close()
    with pytest.raises(ValueError, match="render_mode 'human' is not valid"):
        ftsr_bench.make_parallel_env(num_envs=8, render_mode="human")


def test_bad_actions_are_refused_before_they_reach_the_simulator():
    env = ftsr_bench.make_env(num_envs=2, seed=0)
    env.reset(seed=0)
    t0, state0 = env.task.t.copy(), env.task.backend.state().joint_pos.copy()
    with pytest.raises(ValueError, match=r"actions shape \(3, 8\) is not valid; valid: \(2, 8\)"):
        env.step(np.zeros((3, 8)))
    a = np.zeros((2, 8))
    a[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"actions of env\(s\) \[1\] are not finite"):
        env.step(a)
    a[1, 4] = np.inf   # an infinite action is as wrong: clipping would hide it
    with pytest.raises(ValueError, match="not finite"):
        env.step(a)
    # refused before anything moved: no step counted, the simulator untouched
    assert np.array_equal(env.task.t, t0) and np.array_equal(env.task.backend.state().joint_pos, state0)
    obs, *_ = env.step(np.full((2, 8), 10.0))   # out of range but finite: clipped, as before
    assert np.isfinite(obs).all()
    par = ftsr_bench.make_parallel_env(num_envs=8)
    par.reset(seed=0)
    with pytest.raises(ValueError, match=r"agent 'nobody' is not valid; valid: teacher_0 .. student_1"):
        par.step({"nobody": np.zeros(8)})
    with pytest.raises(ValueError, match=r"action of 'student_0' has shape \(3,\); valid: \(8,\)"):
        par.step({"student_0": np.zeros(3)})
    with pytest.raises(ValueError, match="not finite"):
        par.step({"teacher_2": np.full(8, np.nan)})


def test_a_subset_of_poses_is_sampled_alone():
    t = FallRecoveryTask(TaskConfig(num_envs=64, randomize=False, pose="front+back"))
    counts = np.bincount(t.pose_idx, minlength=4)
    assert counts[2] == counts[3] == 0 and counts[0] > 16 and counts[1] > 16, counts
    with pytest.raises(ValueError, match="pose 'front\\+front' is not valid.*joined by"):
        TaskConfig(pose="front+front")


def test_stage_heights_override_sets_targets_and_thresholds():
    """--stage-heights replaces the robot's h1, h2, h3: the stage's target and the 2/3 rule's
    thresholds (a lying robot, base ~0.05-0.2 m, is above an h1 of 0.01 m and below the default 0.40)."""
    def run(heights):
        t = FallRecoveryTask(TaskConfig(num_envs=4, randomize=False, pose="back", initial_stage=1,
                                        unactuated_s=0.0, assist="none", stage_heights=heights))
        for _ in range(50):                              # the spawn drop: down and lying by 1 s
            t.step(np.zeros((4, 8)))
        t.end_rollout(1)
        for _ in range(10):
            t.step(np.zeros((4, 8)))
        return t, t.end_rollout(2)
    t, stats = run(None)
    assert t.schedule.h_cmd == 0.60 and stats["frac_above_h1"] == 0.0
    t, stats = run((0.01, 0.70, 0.80))
    assert t.schedule.h_cmd == 0.70 and t.schedule.heights == (0.01, 0.70, 0.80)
    assert stats["frac_above_h1"] == 1.0 and stats["frac_above_h2"] == 0.0
    assert eval_config(t.cfg, "mujoco", "flat", 2, 0).stage_heights is None   # the protocol: the robot's
    with pytest.raises(ValueError, match="stage_heights \\(0.6, 0.4, 0.75\\) is not valid"):
        TaskConfig(stage_heights=(0.6, 0.4, 0.75))


def test_initial_stage_and_adaptive_scale_in_the_task():
    t = FallRecoveryTask(TaskConfig(num_envs=4, randomize=False, pose="back", initial_stage=1, episode_s=1.0,
                                    force=ForceGuidanceConfig(schedule="adaptive", adapt_start=0.5)))
    assert t.stage == 1 and t.force_scale == 0.5
    for _ in range(40):
        t.step(np.zeros((4, 8)))
    t.end_rollout(1)
    assert t.force_scale == 0.5                          # first episodes: s is held
    for _ in range(20):                                  # lying: the rollouts fail ...
        t.step(np.zeros((4, 8)))
    t.end_rollout(2)
    assert t.force_scale == pytest.approx(0.505)         # ... so s is given back one step
    assert t.stage == 1                                  # and the stage never regresses by default
    assert FallRecoveryTask(TaskConfig(num_envs=2, single_stage=2, initial_stage=1)).stage == 2


def test_pose_curriculum_samples_failed_poses_more():
    t = FallRecoveryTask(TaskConfig(num_envs=8, randomize=False, pose_curriculum=True, assist="none"))
    t.pose_success[:] = (1.0, 0.0, 0.5, 0.5)            # front mastered, back always failing
    w = np.array([0.2, 1.2, 0.7, 0.7])
    assert np.allclose(t.poses.weights, w / w.sum())
    counts = np.bincount([("front", "back", "left", "right").index(p) for p in t.poses.sample(np.arange(8000), t.rng)],
                         minlength=4)
    assert np.allclose(counts / 8000, w / w.sum(), atol=0.02)
    # episode outcomes move each pose's smoothed success by 5 % of the gap
    t.pose_idx[:] = (0, 0, 1, 1, 2, 2, 3, 3)
    heights = np.array([0.1, 0.1, 0.7, 0.7, 0.7, 0.1, 0.7, 0.7])
    t.poses.episode_end(t.pose_idx[np.arange(8)], t.episode_succeeded(np.arange(8), heights))
    assert np.allclose(t.pose_success, (0.95, 0.05, 0.5, 0.525))
    # without the flag the poses stay uniform
    u = FallRecoveryTask(TaskConfig(num_envs=2, randomize=False, assist="none"))
    u.pose_success[:] = (1.0, 0.0, 0.5, 0.5)
    c = np.bincount([("front", "back", "left", "right").index(p) for p in u.poses.sample(np.arange(8000), u.rng)])
    assert np.allclose(c / 8000, 0.25, atol=0.02)


def test_assist_per_pose_gives_each_pose_its_own_adaptive_scale():
    """With assist_per_pose each pose's s moves by the band on that pose's assisted episodes
    only; the env help levels, the step info and the saved state follow."""
    force = ForceGuidanceConfig(schedule="adaptive", adapt_statistic="episode_success", adapt_start=0.8)
    cfg = TaskConfig(num_envs=8, randomize=False, pose="front+back", episode_s=2.0, assist_per_pose=True,
                     force=force)
    t = FallRecoveryTask(cfg)
    t.in_first_episode[:] = False
    assert np.allclose(t.pose_scales, 0.8) and t.force_scale == pytest.approx(0.8)
    # outcomes as the task counts them: front episodes all succeed, back ones all fail
    t._ep_stats_pose[0] = (5, 5)
    t._ep_stats_pose[1] = (4, 0)
    t._stats[3] = 1.0                                   # an actuated rollout
    stats = t.end_rollout(1)
    assert np.allclose(t.pose_scales, (0.795, 0.805, 0.8, 0.8))   # left/right: no episodes, held
    assert stats["force_scale/front"] == pytest.approx(0.795) and stats["force_scale/back"] == pytest.approx(0.805)
    assert t.force_scale == pytest.approx(np.mean([0.795, 0.805, 0.8, 0.8]))
    # later rollouts move each pose's average by its share of the episodes (front 6 of 8 here)
    t._ep_stats_pose[0], t._ep_stats_pose[1], t._stats[3] = (6, 0), (2, 2), 1.0
    t.end_rollout(2)
    assert t.help.pose_adaptive[0].ema == pytest.approx(1.0 - 0.3 * 0.75)
    assert t.help.pose_adaptive[1].ema == pytest.approx(0.0 + 0.3 * 0.25)
    assert np.allclose(t.pose_scales, (0.79, 0.81, 0.8, 0.8))
    # each env's help is its pose's s (0 for dropout episodes)
    t.pose_idx[:] = (0, 1, 0, 1, 0, 1, 0, 1)
    t.assist_on[:] = True
    t.assist_on[7] = False
    assert np.allclose(t.episode_force_scale(np.arange(8)), [0.79, 0.81] * 3 + [0.79, 0.0])
    # real episodes: motionless robots on their back (assisted) stand up with the full help;
    # every assisted back episode is counted, and none of another pose
    u = FallRecoveryTask(dataclasses.replace(cfg, pose="back", force=dataclasses.replace(force, adapt_start=1.0)))
    for _ in range(101):
        _, _, _, _, info = u.step(np.zeros((8, 8)))
        if "final_pose" in info:
            assert np.all(info["final_pose"] == 1)
    assert u._ep_stats_pose[1, 0] == 8 and u._ep_stats_pose[1, 1] == 8 and u._ep_stats_pose[[0, 2, 3]].sum() == 0
    # the schedules are saved with the task, in types a checkpoint can be read back with
    # (torch.load(weights_only=True) refuses numpy scalars: the per-pose share once made the
    # averages np.float64 and such a run's checkpoints could not be loaded)
    buf = io.BytesIO()
    torch.save(t.state_dict(), buf)
    buf.seek(0)
    d = torch.load(buf, weights_only=True)
    assert [type(a["ema"]) for a in d["pose_adaptive"]] == [float, float, type(None), type(None)]
    v = FallRecoveryTask(cfg)
    v.load_state_dict(d)
    assert np.array_equal(v.pose_scales, t.pose_scales)
    with pytest.raises(ValueError, match="assist_per_pose"):
        TaskConfig(assist_per_pose=True)                # needs the adaptive schedule on episode success


def test_assist_split_below_keeps_one_scale_until_it_falls_there_then_one_per_pose():
    """assist_split_below: the one s moves by the band on all poses' episodes until it is at or
    below the level, then each pose gets a copy of it (s, average, lowest s) and its own band;
    before the split the run is the one-s run, and the split survives a save and load."""
    force = ForceGuidanceConfig(schedule="adaptive", adapt_statistic="episode_success", adapt_start=0.21,
                                adapt_giveback=0.1)
    cfg = TaskConfig(num_envs=8, randomize=False, episode_s=2.0, assist_split_below=0.2, force=force)
    t, one = FallRecoveryTask(cfg), FallRecoveryTask(dataclasses.replace(cfg, assist_split_below=None))
    for task in (t, one):
        task.in_first_episode[:] = False
    def rollout(task, front, back):   # (episodes, successes) of the front and back poses
        task._ep_stats_pose[:] = 0
        task._ep_stats_pose[0], task._ep_stats_pose[1], task._stats[3] = front, back, 1.0
        return task.end_rollout()
    # above the level: the one s (pooled 6 of 8 = 0.75 > 0.5, s 0.21 -> 0.205), as without the rule
    stats = rollout(t, (4, 4), (4, 2))
    rollout(one, (4, 4), (4, 2))
    assert t.help.pose_adaptive is None and t.force_scale == pytest.approx(0.205) == one.force_scale
    assert stats["force_scale/front"] == pytest.approx(0.205) == stats["force_scale/right"]
    # the next rollout takes it to 0.2: the split, each pose from the one s's state
    rollout(t, (4, 4), (4, 2))
    assert t.help.pose_adaptive is not None and np.allclose(t.pose_scales, 0.2)
    assert all(a.ema == pytest.approx(t.help.adaptive.ema) and a.lowest == pytest.approx(0.2) for a in t.help.pose_adaptive)
    # from then on each pose by its own episodes: front all succeed, back all fail. The back's
    # average starts at the one s's (0.75) and takes two rollouts to fall into the band (s 0.19),
    # then the help comes back up to its lowest s plus the give-back 0.1; left/right had none
    for _ in range(60):
        rollout(t, (4, 4), (4, 0))
    assert np.allclose(t.pose_scales, (0.0, 0.29, 0.2, 0.2))
    assert t.help.adaptive.scale == pytest.approx(0.2)   # the one s is no longer moved
    # saved and loaded: split stays split; a task saved before its split loads unsplit
    v = reloaded(t, cfg)
    assert v.help.pose_adaptive is not None and np.array_equal(v.pose_scales, t.pose_scales)
    w = FallRecoveryTask(cfg)
    w.load_state_dict(FallRecoveryTask(cfg).state_dict())
    assert w.help.pose_adaptive is None and w.force_scale == pytest.approx(0.21)
    for bad in (dict(assist_per_pose=True), dict(force=ForceGuidanceConfig()), dict(assist_split_below=1.5)):
        with pytest.raises(ValueError, match="assist_split_below"):
            TaskConfig(**{"assist_split_below": 0.2, "force": force, **bad})


def test_assist_dropout_switches_whole_episodes_off():
    cfg = TaskConfig(num_envs=64, randomize=False, pose="back", unactuated_s=0.0, assist_dropout=0.5)
    t = FallRecoveryTask(cfg)
    on = t.assist_on.copy()
    assert 16 < on.sum() < 48                                   # about half the episodes assisted
    t.step(np.zeros((64, 8)))
    _, _, _, _, info = t.step(np.zeros((64, 8)))
    fz = info["force"][:, 2]
    assert np.all(fz[~on] == 0.0) and np.all(fz[on] > 0.0)     # lying robots: k ~ 1 where assisted
    assert np.all(info["costs"][~on] == 0.0)
    none = FallRecoveryTask(dataclasses.replace(cfg, assist_dropout=1.0))
    _, _, _, _, info = none.step(np.zeros((64, 8)))
    assert np.all(info["force"] == 0.0)
    with pytest.raises(ValueError, match="assist_dropout"):
        TaskConfig(assist_dropout=1.5)


def test_rollout_stats_keep_assisted_and_unassisted_episodes_apart():
    """A motionless robot lying on its back ends a 2 s episode standing only when the full assist
    (s = 1) carries it: the rollout reports 100 % assisted and 0 % unassisted success."""
    t = FallRecoveryTask(TaskConfig(num_envs=64, episode_s=2.0, assist_dropout=0.5, randomize=False,
                                    pose="back"))
    for _ in range(101):
        t.step(np.zeros((64, 8)))
    stats = t.end_rollout(1)
    assert stats["assisted_episode_success"] == 1.0 and stats["unassisted_episode_success"] == 0.0
    quiet = t.end_rollout(2)                      # no episode ended since: neither is reported
    assert "assisted_episode_success" not in quiet and "unassisted_episode_success" not in quiet


def test_assist_spread_gives_each_episode_its_own_level_below_s():
    """With assist_spread w each episode's time factor is max(0, s - w v), v ~ U(0, 1) drawn per
    episode; the costs follow the applied wrench."""
    cfg = TaskConfig(num_envs=256, randomize=False, pose="back", unactuated_s=0.0)
    full = FallRecoveryTask(cfg)                                  # time schedule, iteration 0: s = 1
    spread = FallRecoveryTask(dataclasses.replace(cfg, assist_spread=0.8))
    v = spread.assist_offset.copy()
    assert v.min() >= 0 and v.max() < 1 and abs(v.mean() - 0.5) < 0.05 and v.std() > 0.25
    a = np.zeros((256, 8))
    _, _, _, _, i_full = full.step(a)
    _, _, _, _, i_spread = spread.step(a)
    level = 1.0 - 0.8 * v
    assert np.all(i_full["force"][:, 2] > 0)
    assert np.allclose(i_spread["force"], i_full["force"] * level[:, None])
    assert np.allclose(i_spread["costs"], i_full["costs"] * level[:, None])
    # below s = spread the levels are clipped at 0 (some episodes get no help)
    late = FallRecoveryTask(dataclasses.replace(cfg, assist_spread=0.8,
                                                force=dataclasses.replace(cfg.force, t_tag=10)))
    late.iteration = 7                                            # s = 0.3
    _, _, _, _, info = late.step(a)
    s_env = np.maximum(0.0, 0.3 - 0.8 * late.assist_offset)
    assert np.any(s_env == 0) and np.all((info["force"][:, 2] == 0) == (s_env == 0))
    with pytest.raises(ValueError, match="assist_spread"):
        TaskConfig(assist_spread=-0.1)


def test_assist_motor_speed_gives_assisted_episodes_headroom_that_comes_off_with_s():
    """With assist_motor_speed K each assisted episode's motors have no-load speeds x (1 + K s_ep),
    s_ep its own time factor (spread included); unassisted (dropout) episodes have the robot's."""
    cfg = TaskConfig(num_envs=128, randomize=False, pose="back", unactuated_s=0.0, assist_spread=0.5,
                     assist_dropout=0.25, assist_motor_speed=3.0,
                     force=ForceGuidanceConfig(schedule="adaptive", adapt_start=0.6))
    task = FallRecoveryTask(cfg)
    act, v0 = task.backend.act, task.backend.act.vmax0
    s_ep = np.maximum(0.0, 0.6 - 0.5 * task.assist_offset)
    on = task.assist_on
    assert 0 < (~on).sum() < 64
    assert np.allclose(act.vmax[on], v0 * (1 + 3.0 * s_ep[on])[:, None])
    assert np.allclose(act.vmax[~on], v0)
    assert np.allclose(task.episode_force_scale(np.arange(128)), np.where(on, s_ep, 0.0))
    # the help's force uses the same per-episode levels
    _, _, _, _, info = task.step(np.zeros((128, 8)))
    assert np.all(info["force"][~on] == 0) and np.all(info["force"][on & (s_ep > 0), 2] > 0)
    # at s = 0 a fresh episode has the robot's own motors
    task.help.adaptive.scale = 0.0
    task._reset(np.arange(128))
    assert np.allclose(act.vmax, v0)
    with pytest.raises(ValueError, match="assist_motor_speed"):
        TaskConfig(assist_motor_speed=-1.0)


def test_assisted_frac_above_h2_counts_only_the_assisted_episodes_steps():
    """frac_above_h2 is over every actuated env-step; assisted_frac_above_h2 over those of the
    assisted episodes only, so dropout episodes (lying) do not hold the adaptive band down.
    Standing resets put every robot above h2 = 0.60 m; the dropout envs are then laid low by
    hand (their height read as 0.1 m) to separate the two."""
    cfg = TaskConfig(num_envs=64, randomize=False, standing_reset=True, unactuated_s=0.0,
                     assist_dropout=0.5, force=ForceGuidanceConfig(schedule="adaptive",
                     adapt_statistic="assisted_frac_above_h2", adapt_low=0.3, adapt_high=0.5))
    task = FallRecoveryTask(cfg)
    off = ~task.assist_on
    assert 10 < off.sum() < 54
    real_refresh = task._refresh_derived
    def lay_low():                # the dropout envs' height read as if lying
        real_refresh()
        task.height[off] = 0.1
    task._refresh_derived = lay_low
    task.in_first_episode[:] = False   # the band acts from the first rollout here
    task.step(np.zeros((64, 8)))       # (the laid-low envs end as fallen; counted before their reset)
    stats = task.end_rollout(1)
    assert stats["frac_above_h2"] <= 1 - off.mean() + 1e-9
    assert stats["assisted_frac_above_h2"] == 1.0
    assert task.help.adaptive.scale == pytest.approx(1.0 - cfg.force.adapt_step)   # withdrawn: 1.0 > 0.5
    quiet = task.end_rollout(2)                    # no step since: no assisted env-step counted
    assert np.isnan(quiet["assisted_frac_above_h2"])


def test_dr_friction_follows_the_papers_combine_rule():
    """The DR table's robot friction mu ~ U(0.1, 1.7) reaches the contact as (mu + 1) / 2 (PhysX's
    average against legged_gym's ground, the paper's simulator) by default, as mu with "robot"."""
    from ftsr_bench.task import contact_friction
    assert np.allclose(contact_friction([0.1, 1.0, 1.7]), [0.55, 1.0, 1.35])
    assert np.allclose(contact_friction([0.1, 1.7], "robot"), [0.1, 1.7])
    seen = {}
    for rule in ("average", "robot"):
        task = FallRecoveryTask(TaskConfig(num_envs=64, friction_combine=rule))
        fr = task.backend.batch.expanded("geom_friction")[:, task.backend.robot_geoms[0], 0]
        seen[rule] = fr
        task.backend.close()
    assert 0.55 <= seen["average"].min() and seen["average"].max() <= 1.35
    assert seen["robot"].min() < 0.3 and seen["robot"].max() > 1.5
    with pytest.raises(ValueError, match="friction_combine"):
        TaskConfig(friction_combine="max")


def test_dr_restitution_follows_the_papers_combine_rule():
    """The DR table's robot restitution e ~ U(0.3, 1.0) reaches the contact as e / 2 (PhysX's
    average against legged_gym's ground restitution 0) by default, as e with "robot". MuJoCo
    maps it onto the contact damping ratio (1 - 0.5 (clip(e, 0.3, 1) - 0.3) / 0.7)."""
    from ftsr_bench.task import contact_restitution
    assert np.allclose(contact_restitution([0.3, 1.0]), [0.15, 0.5])
    assert np.allclose(contact_restitution([0.3, 1.0], "robot"), [0.3, 1.0])
    seen = {}
    for rule in ("average", "robot"):
        task = FallRecoveryTask(TaskConfig(num_envs=64, restitution_combine=rule))
        seen[rule] = task.backend.batch.expanded("geom_solref")[:, task.backend.robot_geoms[0], 1]
        task.backend.close()
    # average: e / 2 <= 0.5 -> damping ratio >= 1 - 0.5 * 0.2 / 0.7; robot: down to ~0.5
    assert seen["average"].min() >= 1 - 0.5 * 0.2 / 0.7 - 1e-9 and seen["average"].max() <= 1.0
    assert seen["robot"].min() < 0.6
    with pytest.raises(ValueError, match="restitution_combine"):
        TaskConfig(restitution_combine="max")


def test_dr_ranges_are_part_of_the_task_config_and_the_protocol_resets_them():
    """`TaskConfig.dr` is what `_reset` samples (a narrowed friction range reaches every contact);
    the evaluation protocol puts the paper's table back unless a diagnostic passes its own."""
    from ftsr_bench.config import DomainRandomization
    narrow = DomainRandomization(friction=(0.5, 0.5))
    task = FallRecoveryTask(TaskConfig(num_envs=8, dr=narrow))
    fr = task.backend.batch.expanded("geom_friction")[:, task.backend.robot_geoms[0], 0]
    task.backend.close()
    assert np.allclose(fr, 0.75)        # (0.5 + ground 1.0) / 2, the average rule
    trained = TaskConfig(dr=narrow)
    assert eval_config(trained, "mujoco", "flat", 4, 0).dr == DomainRandomization()
    assert eval_config(trained, "mujoco", "flat", 4, 0, dr=narrow).dr == narrow
    with pytest.raises(ValueError, match="friction"):
        DomainRandomization(friction=(1.0, 0.5))
    with pytest.raises(ValueError, match="euler_noise"):
        DomainRandomization(euler_noise=-0.1)
    with pytest.raises(ValueError, match="dr"):
        TaskConfig(dr={"friction": (0.5, 0.5)})


def test_evaluation_crosses_every_pose_with_every_terrain_level():
    """Evaluation cycles the poses over the env index; spawning blocks of four envs per tile
    puts every pose on every slope level (before, pose k only ever met level k)."""
    cfg = eval_config(TaskConfig(terrain="slope"), "mujoco", "slope", 32, 0, spawn_type="slope")
    task = FallRecoveryTask(cfg)
    try:
        pairs = set(zip(task.pose_idx.tolist(), task.tile.tolist()))
        assert pairs == {(p, t) for p in range(4) for t in range(4)}
    finally:
        task.backend.close()


def test_episode_success_rule_end_height_or_the_evaluations():
    """TaskConfig.episode_success: "end_height" counts an episode whose base ends above h_succ;
    "rose_and_held" is the evaluation's rule (metrics.EpisodeMetrics: rose above h_succ, never
    below h_fall afterwards). Four scripted 1 s episodes (heights read as set here, h_succ 0.65,
    h_fall 0.30): up at the end; up then fallen; up then crouched at 0.5 m; never up."""
    def script(t):                                   # per-env height at episode step t (1..50)
        up = (t >= 10) & (t <= 20)
        return np.array([0.7 if t > 20 else 0.1,
                         0.7 if up else (0.2 if t > 20 else 0.1),
                         0.7 if up else (0.5 if t > 20 else 0.1),
                         0.1])
    seen = {}
    for rule in ("end_height", "rose_and_held"):
        task = FallRecoveryTask(TaskConfig(num_envs=4, randomize=False, unactuated_s=0.0, episode_s=1.0,
                                           episode_success=rule))
        real_refresh = task._refresh_derived
        def scripted(task=task, real_refresh=real_refresh):
            real_refresh()
            task.height[:] = script(int(task.t[0]) + 1)   # called just before t counts this step
        task._refresh_derived = scripted
        for _ in range(task.max_steps):
            task.step(np.zeros((4, 8)))
        stats = task.end_rollout(1)
        seen[rule] = stats["assisted_episode_success"]
        task.backend.close()
    assert seen["end_height"] == pytest.approx(0.25)          # env 0 only
    assert seen["rose_and_held"] == pytest.approx(0.5)        # envs 0 and 2
    with pytest.raises(ValueError, match="episode_success 'final'.*end_height, rose_and_held"):
        TaskConfig(episode_success="final")


def test_reward_poses_keep_a_term_to_some_poses():
    """--reward-poses: height_floor weighed in stage 1 but kept to episodes from the front pose is
    exactly 0 in the others' envs and unchanged in the front's; the reward differs by that alone."""
    rows = (("height_floor", None, 4.0, None),)
    def run(poses):
        t = FallRecoveryTask(TaskConfig(num_envs=8, randomize=False, initial_stage=1, unactuated_s=0.0,
                                        balanced_poses=True, assist="none", reward_weights=rows,
                                        reward_poses=poses))
        return t, [t.step(np.full((8, 8), 0.3 * np.sin(0.1 * k))) for k in range(30)]
    t_all, every = run(())
    t_front, front = run((("height_floor", ("front",)),))
    is_front = t_front.pose_idx == POSES.index("front")
    assert 0 < is_front.sum() < 8 and np.array_equal(t_all.pose_idx, t_front.pose_idx)
    for a, f in zip(every, front):
        np.testing.assert_array_equal(a[4]["height"], f[4]["height"])      # same physics
        hf_all, hf_front = a[4]["terms"]["height_floor"], f[4]["terms"]["height_floor"]
        assert np.all(hf_all > 0) and np.all(hf_front[~is_front] == 0.0)
        np.testing.assert_array_equal(hf_front[is_front], hf_all[is_front])
        np.testing.assert_allclose(f[1], a[1] - np.where(is_front, 0.0, hf_all), rtol=1e-12, atol=1e-12)
    assert eval_config(t_front.cfg, "mujoco", "flat", 2, 0).reward_poses == ()   # the protocol: every term everywhere
    with pytest.raises(ValueError, match="reward_poses .* is not valid"):
        TaskConfig(reward_poses=(("height_floor", ("top",)),))
    assert TaskConfig(reward_poses=[["no_fly", ["back"]]]).reward_poses == (("no_fly", ("back",)),)


def test_reward_weights_replace_table_ii_rows():
    """--reward-weight replaces a Table II row: wheel_force (off in stage 1 by the table) switched
    on there adds exactly its term to the reward, and 'off' removes orientation's; the other terms
    and the rest of the step stay the same (same seed, same actions)."""
    def run(rows):
        t = FallRecoveryTask(TaskConfig(num_envs=4, randomize=False, pose="front", initial_stage=1,
                                        unactuated_s=0.0, assist="none", reward_weights=rows))
        out = [t.step(np.full((4, 8), 0.3 * np.sin(0.1 * k))) for k in range(40)]
        return t, out
    t0, base = run(())
    t1, over = run((("wheel_force", 4.0, 4.0, None), ("orientation", -2.6, None, -10.0),
                    ("height_floor", None, 2.0, None)))
    assert t1.rewards.w[t1.rewards.names.index("wheel_force")].tolist()[1] == 4.0
    assert "height_floor" not in t0.rewards.names     # outside Table II: off without a row
    wheel = np.concatenate([o[4]["terms"]["wheel_force"] for o in over])
    orient = np.concatenate([b[4]["terms"]["orientation"] for b in base])
    assert np.all(np.concatenate([b[4]["terms"]["wheel_force"] for b in base]) == 0.0) and wheel.max() > 0
    assert np.all(orient < 0) and np.all(np.concatenate([o[4]["terms"]["orientation"] for o in over]) == 0.0)
    h1 = t1.schedule.heights[0]
    for b, o in zip(base, over):
        np.testing.assert_array_equal(b[4]["height"], o[4]["height"])    # same physics
        # stage 0's target pull, saturating at 1 above h1 (rewards.TERMS["height_floor"])
        floor = 2.0 * 0.02 * np.exp(-8.3 * (np.minimum(o[4]["height"], h1) - h1) ** 2)
        np.testing.assert_allclose(o[4]["terms"]["height_floor"], floor, rtol=1e-12)
        np.testing.assert_allclose(o[1], b[1] + o[4]["terms"]["wheel_force"] - b[4]["terms"]["orientation"]
                                   + floor, rtol=1e-12, atol=1e-12)
    assert eval_config(t1.cfg, "mujoco", "flat", 2, 0).reward_weights == ()   # the protocol: Table II
    assert TaskConfig(reward_weights=[["no_fly", None, 1, None]]).reward_weights == (("no_fly", None, 1, None),)
    with pytest.raises(ValueError, match="reward_weights \\('wheel', 1.0, 1.0, 1.0\\) is not valid"):
        TaskConfig(reward_weights=(("wheel", 1.0, 1.0, 1.0),))
    with pytest.raises(ValueError, match="one row per term"):
        TaskConfig(reward_weights=(("no_fly", 1.0, 1.0, 1.0), ("no_fly", 0.0, 0.0, 0.0)))
    for bad_weight in (float("nan"), float("inf"), True, "1"):   # a bool or a string is not a weight
        with pytest.raises(ValueError, match="reward_weights"):
            TaskConfig(reward_weights=(("no_fly", bad_weight, 1.0, 1.0),))


def test_stood_reward_stage_gives_a_standing_episode_the_stand_s_reward():
    """stood_reward_stage=2: an episode that has risen above h_succ (here: reset standing) is
    rewarded with r^w's weights (its velocity-tracking terms are on) while the rollout's stage
    stays 1; without it every env has the rollout's stage, and r^w's terms are off in stage 1."""
    def first_steps(stood):
        t = FallRecoveryTask(TaskConfig(num_envs=4, randomize=False, standing_reset=True, unactuated_s=0.0,
                                        assist="none", initial_stage=1, stood_reward_stage=stood))
        for _ in range(3):
            *_, info = t.step(np.zeros((4, 8)))
        return t, info
    t, info = first_steps(2)
    assert t.stage == 1 and np.all(t._ep_rose) and list(t.reward_stages()) == [2, 2, 2, 2]
    assert np.all(info["terms"]["lin_vel"] > 0) and np.all(info["terms"]["ang_vel"] > 0)
    t, info = first_steps(None)
    assert list(t.reward_stages()) == [1, 1, 1, 1]
    assert np.all(info["terms"]["lin_vel"] == 0) and np.all(info["terms"]["ang_vel"] == 0)
    t._ep_fell_after[:2] = True          # risen and fallen again: back to the rollout's stage
    t.cfg = dataclasses.replace(t.cfg, stood_reward_stage=2)
    assert list(t.reward_stages()) == [1, 1, 2, 2]
    with pytest.raises(ValueError, match="stood_reward_stage 3 is not valid; valid choices: None, 0, 1, 2"):
        TaskConfig(stood_reward_stage=3)
