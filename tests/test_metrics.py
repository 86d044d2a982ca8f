import numpy as np

from ftsr_bench.metrics import EpisodeMetrics, summarize


def run(heights, feet=None, q=None):
    n = 1
    m = EpisodeMetrics(n, np.arange(2), h_succ=0.65, h_fall=0.30, unactuated_steps=0)
    for t, h in enumerate(heights):
        qq = np.zeros((1, 2)) if q is None else q[t][None]
        fp = np.zeros((1, 2, 3)) if feet is None else feet[t][None]
        m.update(np.array([h]), qq, np.ones((1, 2)), np.ones((1, 2)), fp)
    return m.result()


def test_rise_is_success():
    r = run([0.1, 0.2, 0.5, 0.7, 0.72, 0.71])
    assert r["success"][0]


def test_rise_then_fall_is_failure():
    r = run([0.1, 0.5, 0.7, 0.72, 0.4, 0.25, 0.2])
    assert r["stood"][0] and not r["success"][0]


def test_never_rise():
    assert not run([0.1, 0.2, 0.3, 0.6])["success"][0]


def test_the_first_drop_after_rising_is_timed():
    # above 0.65 m at the 3rd step (0.06 s), below 0.30 m at the 6th (0.12 s) and again at the 7th;
    # the start below 0.30 m is not a drop: it came before the rise
    r = run([0.1, 0.5, 0.7, 0.72, 0.4, 0.25, 0.2, 0.8])
    assert r["fell_after"][0] and not r["success"][0]
    assert np.isclose(r["fall_time_s"][0], 0.12)
    r = run([0.1, 0.2, 0.7, 0.7])
    assert not r["fell_after"][0] and np.isnan(r["fall_time_s"][0])


def test_summary_splits_the_failures():
    # 4 episodes: one stands, one rose and fell at 2 s, one at 7 s, one never rose
    per = {"success": np.array([True, False, False, False]), "stood": np.array([True, True, True, False]),
           "fell_after": np.array([False, True, True, False]),
           "fall_time_s": np.array([np.nan, 2.0, 7.0, np.nan]),
           "e_feet": np.ones(4), "e_smth": np.ones(4), "e_engy": np.ones(4)}
    s = summarize(per)
    assert (s["success_rate"], s["rose_rate"], s["fell_after_rising_rate"], s["fall_time_s"]) == (25.0, 75.0, 50.0, 4.5)
    s = summarize(per, ids=np.array([0, 3]))
    assert (s["rose_rate"], s["fell_after_rising_rate"], s["fall_time_s"]) == (50.0, 0.0, None)


def test_feet_smoothness_energy():
    # feet move 1 cm per step (x) after standing at step 2 (0-based)
    heights = [0.2, 0.3, 0.7, 0.7, 0.7]
    feet = [np.array([[0.01 * t, 0, 0], [0, 0, 0]]) for t in range(5)]
    q = [np.array([0.0, 0.0]), np.array([0.1, 0.0]), np.array([0.3, 0.0]), np.array([0.6, 0.0]),
         np.array([1.0, 0.0])]
    r = run(heights, feet, q)
    # standing from step index 3 on (stood is set at the end of step 2): 2 steps with 1 cm^2 each
    assert np.isclose(r["e_feet"][0], 2 * 1.0 / (2 + 1))
    # second differences: 0.1, 0.1, 0.1 rad at steps 2, 3, 4 -> (0.01 * 180 / pi) each
    assert np.isclose(r["e_smth"][0], 0.01 * 180 / np.pi)
    # energy |qdot| |tau| dt over 2 joints, summed over the pre-standing steps (HoST's code sums;
    # the mean per step it replaced was 0.04 here)
    # the pre-standing steps are the first three (stood is set at the end of step 2)
    assert np.isclose(r["e_engy"][0], 3 * 2 * 1.0 * 0.02)


def test_summary_over_successes():
    per = {"success": np.array([True, False, True, True]), "e_feet": np.array([1.0, 100.0, 3.0, 2.0]),
           "e_smth": np.zeros(4), "e_engy": np.ones(4)}
    s = summarize(per)
    assert s["success_rate"] == 75.0 and s["episodes"] == 4 and np.isclose(s["e_feet"], 2.0)


def test_eval_protocol_ignores_training_only_options():
    """A checkpoint trained with staggered 6 s episodes, assist dropout and a pose curriculum is
    still evaluated on the fixed protocol: every env starts its one 10 s episode at t = 0."""
    from ftsr_bench.config import TaskConfig
    from ftsr_bench.evaluate import EVAL_EPISODE_S, eval_config
    from ftsr_bench.force import ForceGuidanceConfig
    from ftsr_bench.task import FallRecoveryTask
    train_cfg = TaskConfig(num_envs=512, episode_s=6.0, stagger_start=True, assist_dropout=0.3,
                           assist_spread=1.0, assist_motor_speed=3.0, pose_curriculum=True, idle_s=2.0,
                           force=ForceGuidanceConfig(schedule="adaptive", adapt_statistic="episode_success"),
                           assist_per_pose=True)
    cfg = eval_config(train_cfg, "mujoco", "flat", 8, 5)
    assert (cfg.episode_s, cfg.stagger_start, cfg.assist_dropout, cfg.pose_curriculum, cfg.assist) == \
        (EVAL_EPISODE_S, False, 0.0, False, "none")
    assert cfg.assist_spread == 0.0 and cfg.assist_motor_speed == 0.0 and not cfg.assist_per_pose
    assert cfg.idle_s == TaskConfig.idle_s and cfg.balanced_poses
    t = FallRecoveryTask(cfg)
    assert np.all(t.t == 0)
    assert np.array_equal(t.backend.act.vmax, np.tile(t.backend.act.vmax0, (8, 1)))   # the robot's motors


class _ZeroPolicy:
    """Zero actions for every env (run_policy's deterministic path)."""
    def act_mean(self, g):
        import torch
        return torch.zeros(len(g["policy"]), 8)


class _Recorder:
    def __init__(self):
        self.feet, self.q = [], []

    def update(self, height, joint_pos, joint_vel, joint_torque, foot_pos):
        self.feet.append(foot_pos.copy())
        self.q.append(joint_pos.copy())


def test_the_metrics_read_the_state_a_finished_episode_ended_in():
    """At the step an episode ends the task resets that env to a new spawn; the metrics must get
    the state it ended in. Read after the reset, that last step was a jump of each wheel from the
    lying robot to the spawn above it, which E_feet squared (~45 cm^2 for a robot standing still)."""
    from ftsr_bench.config import TaskConfig
    from ftsr_bench.evaluate import run_policy
    from ftsr_bench.task import FallRecoveryTask
    task = FallRecoveryTask(TaskConfig(num_envs=2, randomize=False, pose="back", assist="none", episode_s=1.0))
    rec = _Recorder()
    run_policy(_ZeroPolicy(), task, task.max_steps, metrics=rec)   # the last step ends both episodes
    step = lambda a, b: np.abs(a - b).max() * 100.0  # noqa: E731 - cm
    assert step(rec.feet[-1], rec.feet[-2]) < 0.5    # the lying robot's last step, not a jump
    assert step(task.state.foot_pos, rec.feet[-2]) > 2.0    # what the reset put there instead
    assert np.abs(rec.q[-1] - rec.q[-2]).max() < 0.05


def test_a_stand_just_under_the_success_height_is_a_near_miss():
    # 0.64 m held: 1 cm under the 0.65 m rule, a failure counted apart; 0.55 m is not near; a rise
    # above 0.65 m is a success, not a near miss
    assert run([0.1, 0.5, 0.64, 0.64])["near_miss"][0]
    assert not run([0.1, 0.5, 0.55, 0.55])["near_miss"][0]
    r = run([0.1, 0.5, 0.66, 0.64])
    assert r["success"][0] and not r["near_miss"][0]
    per = {"success": np.array([True, False, False, False]), "stood": np.array([True, False, False, False]),
           "fell_after": np.zeros(4, bool), "fall_time_s": np.full(4, np.nan),
           "near_miss": np.array([False, True, True, False]),
           "e_feet": np.ones(4), "e_smth": np.ones(4), "e_engy": np.ones(4)}
    assert summarize(per)["near_miss_rate"] == 50.0
