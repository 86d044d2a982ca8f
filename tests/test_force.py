import numpy as np
import pytest

from ftsr_bench.force import (AdaptiveScale, ForceCurriculum, ForceCurriculumConfig, ForceGuidanceConfig,
                              assist_costs, assist_wrench, upright_rotation_vector)
from ftsr_bench.rotations import quat_from_euler

CFG = ForceGuidanceConfig(f_max=400.0, mu=8.0, t_max=10.0, t_tag=300)
UP = np.array([[1.0, 0, 0, 0]])


def test_zero_at_or_above_h_cmd():
    f, t = assist_wrench(np.array([0.6, 0.7, 1.0]), np.array([0.6, 0.6, 0.6]), np.repeat(UP, 3, 0), 0, CFG)
    assert np.all(f == 0) and np.all(t == 0)


def test_k_at_zero_height():
    f, _ = assist_wrench(np.array([0.0]), np.array([0.4]), UP, 0, CFG)
    assert np.isclose(f[0, 2], 400.0 * (1 - np.exp(-8.0 * 0.4)))
    assert np.allclose(f[0, :2], 0.0)


def test_time_factor_schedule():
    h, hc = np.array([0.1]), np.array([0.4])
    k = 1 - np.exp(-8.0 * 0.3)
    for it, s in ((0, 1.0), (150, 0.5), (300, 0.0), (1000, 0.0)):
        f, t = assist_wrench(h, hc, UP, it, CFG)
        assert np.isclose(f[0, 2], 400 * k * s)


def test_torque_zero_upright_and_yaw_free():
    q = quat_from_euler(np.zeros(1), np.zeros(1), np.array([1.2]))   # pure yaw: upright
    _, t = assist_wrench(np.array([0.1]), np.array([0.4]), q, 0, CFG)
    assert np.allclose(t, 0.0, atol=1e-12)


@pytest.mark.parametrize("roll,pitch", [(0.7, 0.0), (0.0, -1.2), (0.4, 0.5), (-1.5, 0.2)])
def test_torque_tilted(roll, pitch):
    q = quat_from_euler(np.array([roll]), np.array([pitch]), np.array([0.3]))
    h, hc = np.array([0.2]), np.array([0.6])
    _, t = assist_wrench(h, hc, q, 0, CFG)
    from ftsr_bench.rotations import body_z_axis
    bz = body_z_axis(q)[0]
    tilt = np.arccos(bz[2])
    k = 1 - np.exp(-8.0 * 0.4)
    assert np.isclose(np.linalg.norm(t[0]), k * 1.0 * 10.0 * tilt)
    assert abs(t[0, 2]) < 1e-12                           # horizontal axis: yaw never assisted
    # rotating about that axis by the tilt brings the body z axis onto world z
    axis = t[0] / np.linalg.norm(t[0])
    c, s = np.cos(tilt), np.sin(tilt)
    rotated = bz * c + np.cross(axis, bz) * s + axis * np.dot(axis, bz) * (1 - c)
    assert np.allclose(rotated, [0, 0, 1], atol=1e-9)


def test_upside_down_uses_body_y():
    q = quat_from_euler(np.array([np.pi]), np.zeros(1), np.zeros(1))
    w = upright_rotation_vector(q)
    assert np.isclose(np.linalg.norm(w), np.pi)
    assert np.allclose(np.abs(w[0] / np.pi), [0, 1, 0], atol=1e-9)


def test_costs():
    f = np.array([[0, 0, 200.0]])
    t = np.array([[3.0, 4.0, 0.0]])
    assert np.allclose(assist_costs(f, t, CFG), [[0.5, 0.5]])


def test_host_curriculum_law():
    """HoST's curriculum per env, as its `update_force_curriculum(env_ids)`: the force acts only
    while nearly upright, and a batch of resets whose envs stood up on average lowers only
    those envs' force and rescaler (one shared force lost it at nearly every step)."""
    c = ForceCurriculum(ForceCurriculumConfig(f_start=100.0, f_step=20.0, success_height=0.65), num_envs=3)
    f, t = c.wrench(np.array([-0.95, -0.5, -0.95]))
    assert np.allclose(f[:, 2], [100.0, 0.0, 100.0]) and np.all(t == 0)   # only while nearly upright
    c.on_reset(np.array([0, 1]), np.array([0.7, 0.66]))
    assert c.force.tolist() == [80.0, 80.0, 100.0] and np.allclose(c.rescale, [0.98, 0.98, 1.0])
    c.on_reset(np.array([2]), np.array([0.3]))           # fell: no change
    c.on_reset(np.array([0, 2]), np.array([0.2, 0.3]))
    assert c.force.tolist() == [80.0, 80.0, 100.0]
    for _ in range(10):
        c.on_reset(np.array([1]), np.array([0.9]))
    assert c.force.tolist() == [80.0, 0.0, 100.0] and c.rescale[1] == pytest.approx(0.78)
    f, _ = c.wrench(np.full(3, -0.95))
    assert f[:, 2].tolist() == [80.0, 0.0, 100.0]
    d = c.state_dict()
    c2 = ForceCurriculum(c.cfg, num_envs=3)
    c2.load_state_dict(d)
    assert c2.force.tolist() == c.force.tolist() and c2.rescale.tolist() == c.rescale.tolist()
    c2.load_state_dict({"force": 60.0, "rescale": 0.9})   # a checkpoint from before: one number for all
    assert c2.force.tolist() == [60.0] * 3 and c2.rescale.tolist() == [0.9] * 3


def test_host_curriculum_in_the_task_is_per_env():
    """In the task, a reset of some envs moves only their force: the others keep theirs."""
    from ftsr_bench.config import TaskConfig
    from ftsr_bench.task import FallRecoveryTask
    t = FallRecoveryTask(TaskConfig(num_envs=4, assist="curriculum", relative_actions=True, randomize=False))
    t.height[:] = (0.8, 0.8, 0.1, 0.1)
    t.curriculum.on_reset(np.array([0, 1]), t.height[[0, 1]])
    assert t.curriculum.force[:2].tolist() == [t.cfg.curriculum.f_start - 20.0] * 2
    assert t.curriculum.force[2:].tolist() == [t.cfg.curriculum.f_start] * 2
    t.step(np.zeros((4, t.J)))   # the per-env rescaler broadcasts over the joints
    t.backend.close()


def test_config_validation():
    with pytest.raises(ValueError, match="t_tag"):
        ForceGuidanceConfig(t_tag=0)
    with pytest.raises(ValueError, match="schedule 'linear' is not valid; valid choices: time, adaptive"):
        ForceGuidanceConfig(schedule="linear")
    with pytest.raises(ValueError, match="adapt_low"):
        ForceGuidanceConfig(adapt_low=0.9, adapt_high=0.5)


def test_adaptive_scale_follows_success():
    cfg = ForceGuidanceConfig(schedule="adaptive", adapt_step=0.1, adapt_high=0.75, adapt_low=0.5)
    a = AdaptiveScale(cfg, smoothing=1.0)      # no smoothing: each rollout decides
    assert a.update(0.9) == pytest.approx(0.9)          # succeeding: withdraw one step
    assert a.update(0.8) == pytest.approx(0.8)
    assert a.update(0.6) == pytest.approx(0.8)          # in the dead band: hold
    assert a.update(0.2) == pytest.approx(0.9)          # failing: give one step back
    for _ in range(20):
        a.update(1.0)
    assert a.scale == 0.0                               # floors at 0 (assistance over)
    b = AdaptiveScale(cfg, smoothing=1.0)
    b.load_state_dict(a.state_dict())
    assert (b.scale, b.ema) == (a.scale, a.ema)
    # the scale replaces the time factor in Eq. 4
    f, _ = assist_wrench(np.array([0.1]), np.array([0.4]), UP, 0, CFG, scale=0.25)
    assert np.isclose(f[0, 2], 400 * (1 - np.exp(-8.0 * 0.3)) * 0.25)


def test_giveback_cap_keeps_s_near_the_lowest_it_reached():
    cfg = ForceGuidanceConfig(schedule="adaptive", adapt_step=0.1, adapt_high=0.75, adapt_low=0.5,
                              adapt_giveback=0.2)
    a = AdaptiveScale(cfg, smoothing=1.0)
    for _ in range(5):
        a.update(0.9)                                   # withdrawn to 0.5
    assert a.scale == pytest.approx(0.5) and a.lowest == pytest.approx(0.5)
    for _ in range(5):
        a.update(0.0)                                   # failing: given back only up to 0.5 + 0.2
    assert a.scale == pytest.approx(0.7)
    a.update(0.9)
    a.update(0.9)                                       # a new low, 0.5 again: the cap stays at 0.7
    a.update(0.9)                                       # 0.4: the cap follows it down
    assert a.lowest == pytest.approx(0.4)
    for _ in range(5):
        a.update(0.0)
    assert a.scale == pytest.approx(0.6)
    b = AdaptiveScale(cfg, smoothing=1.0)
    b.load_state_dict(a.state_dict())                   # exact resume: the lowest s too
    assert (b.scale, b.lowest) == (a.scale, a.lowest)
    legacy = {k: v for k, v in a.state_dict().items() if k != "lowest"}
    b.load_state_dict(legacy)                           # older checkpoints: the saved s stands in
    assert b.lowest == b.scale
    # off (the default, 1): the band gives all the help back
    c = AdaptiveScale(ForceGuidanceConfig(schedule="adaptive", adapt_step=0.1, adapt_high=0.75, adapt_low=0.5),
                      smoothing=1.0)
    for _ in range(5):
        c.update(0.9)
    for _ in range(5):
        c.update(0.0)
    assert c.scale == pytest.approx(1.0)
    with pytest.raises(ValueError, match="adapt_giveback = -0.1 must be in 0..1"):
        ForceGuidanceConfig(schedule="adaptive", adapt_giveback=-0.1)
    with pytest.raises(ValueError, match="needs schedule 'adaptive', not 'time'"):
        ForceGuidanceConfig(schedule="time", adapt_giveback=0.2)


def test_adaptive_smoothing():
    cfg = ForceGuidanceConfig(schedule="adaptive", adapt_step=0.1, adapt_high=0.75, adapt_low=0.5)
    a = AdaptiveScale(cfg, smoothing=0.3)
    a.update(0.0)                   # ema 0 -> raise, capped at 1
    assert a.scale == 1.0
    a.update(1.0)                   # ema 0.3: still below adapt_low -> hold at the cap
    assert a.scale == 1.0 and a.ema == pytest.approx(0.3)
    for _ in range(3):
        a.update(1.0)               # ema 0.51, 0.657, 0.76 -> one step down on the third
    assert a.scale == pytest.approx(0.9)
    # a weight scales the smoothing: a quarter of the episodes moves the average a quarter as far
    w = AdaptiveScale(cfg, smoothing=0.3)
    w.update(0.0)
    w.update(1.0, weight=0.25)
    assert w.ema == pytest.approx(0.075)


def test_assist_wrench_refuses_mismatched_shapes():
    h = np.array([0.1, 0.2])
    with pytest.raises(ValueError, match=r"height \(2,\), h_cmd \(3,\), quat \(2, 4\); valid: \(N,\), \(N,\), \(N, 4\)"):
        assist_wrench(h, np.full(3, 0.6), np.repeat(UP, 2, 0), 0, CFG)
    with pytest.raises(ValueError, match=r"quat \(2, 3\)"):
        assist_wrench(h, np.full(2, 0.6), np.zeros((2, 3)), 0, CFG)
    with pytest.raises(ValueError, match=r"scale shape \(3,\); valid: a number or \(2,\)"):
        assist_wrench(h, np.full(2, 0.6), np.repeat(UP, 2, 0), 0, CFG, scale=np.ones(3))
