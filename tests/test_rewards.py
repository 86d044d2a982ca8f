import numpy as np
import pytest

from ftsr_bench.rewards import EXTRA_TERMS, TABLE_II, TERMS, RewardInputs, RewardTable, StageSchedule


def make_inputs(**kw):
    n = 1
    base = dict(lin_vel_body=np.zeros((n, 3)), ang_vel_body=np.zeros((n, 3)), commands=np.zeros((n, 3)),
                proj_gravity=np.array([[0, 0, -1.0]]), torque=np.zeros((n, 8)), joint_acc=np.zeros((n, 8)),
                joint_vel=np.zeros((n, 8)), joint_pos_leg_err=np.zeros((n, 6)), action=np.zeros((n, 8)),
                last_action=np.zeros((n, 8)), last_last_action=np.zeros((n, 8)), height=np.array([0.4]),
                h_cmd=np.array([0.4]), h_floor=np.array([0.4]), terminated=np.array([False]),
                feet_y_body=np.array([[0.175, -0.175]]),
                leg_left=np.zeros((n, 3)), leg_right_mirrored=np.zeros((n, 3)),
                feet_contact=np.array([[True, True]]), feet_force_z=np.array([271.4]), weight=271.4)
    base.update(kw)
    return RewardInputs(**base)


CASES = {
    "lin_vel": (dict(lin_vel_body=np.array([[0.5, 0.1, 0]]), commands=np.array([[0.8, 0, 0]])),
                np.exp(-8.3 * (0.09 + 0.01))),
    "ang_vel": (dict(ang_vel_body=np.array([[0, 0, 0.2]]), commands=np.array([[0, 0, -0.3]])), np.exp(-8.3 * 0.25)),
    "orientation": (dict(proj_gravity=np.array([[0.6, 0.0, -0.8]])), 0.6),
    "torques": (dict(torque=np.full((1, 8), 2.0)), 32.0),
    "dof_acc": (dict(joint_acc=np.full((1, 8), 10.0)), 800.0),
    "dof_vel": (dict(joint_vel=np.full((1, 8), 0.5)), 2.0),
    "action_rate": (dict(action=np.full((1, 8), 1.0), last_action=np.full((1, 8), 0.5)), 2.0),
    "action_smooth": (dict(action=np.full((1, 8), 1.0), last_action=np.full((1, 8), 0.5),
                           last_last_action=np.full((1, 8), 0.5)), 2.0),
    "dof_pos": (dict(joint_pos_leg_err=np.full((1, 6), 0.1)), 0.06),
    "dof_energy": (dict(joint_vel=np.full((1, 8), 2.0), torque=np.full((1, 8), 3.0)), 288.0),
    "base_height": (dict(height=np.array([0.3]), h_cmd=np.array([0.6])), np.exp(-8.3 * 0.09)),
    "termination": (dict(terminated=np.array([True])), 1.0),
    "feet_distance": (dict(feet_y_body=np.array([[0.3, -0.2]])), 0.15),
    "leg_bias": (dict(leg_left=np.array([[0.3, 0.4, 0.0]]), leg_right_mirrored=np.zeros((1, 3))), 0.5),
    "no_fly": (dict(feet_contact=np.array([[False, False]])), 1.0),
    "wheel_force": (dict(feet_force_z=np.array([135.7])), np.exp(-8.3 * 0.25)),
    "height_floor": (dict(height=np.array([0.15]), h_floor=np.array([0.4])), np.exp(-8.3 * 0.0625)),
    "orientation_at_height": (dict(proj_gravity=np.array([[0.6, 0.0, -0.8]]), height=np.array([0.3]),
                                   h_cmd=np.array([0.6])), 1 - 0.4 * np.exp(-8.3 * 0.09)),
}


def test_height_floor_saturates_above_h1():
    """Stage 0's pull off the ground, without holding the base at h1: 1 at and above h1."""
    x = make_inputs(height=np.array([0.1, 0.3, 0.4, 0.55, 0.9]), h_floor=np.full(5, 0.4), h_cmd=np.full(5, 0.7))
    np.testing.assert_allclose(TERMS["height_floor"](x), np.exp(-8.3 * np.array([0.09, 0.01, 0, 0, 0])))
    assert "height_floor" not in RewardTable().names     # not in Table II: off by default


def test_orientation_at_height_gives_no_credit_for_sitting_upright_on_the_ground():
    """The trap it removes: an upright trunk at 0.15 m (a sit) scores as lying on the front under
    this term, where Table II's orientation scores it as the stand; and from lying to the stand the
    term only falls as the base rises, at any tilt, so no part of a rise costs more than lying."""
    upright, on_front = np.array([[0, 0, -1.0]]), np.array([[1.0, 0, 0]])
    sit = make_inputs(proj_gravity=upright, height=np.array([0.15]), h_cmd=np.array([0.7]))
    lying = make_inputs(proj_gravity=on_front, height=np.array([0.17]), h_cmd=np.array([0.7]))
    stand = make_inputs(proj_gravity=upright, height=np.array([0.7]), h_cmd=np.array([0.7]))
    assert TERMS["orientation"](sit)[0] == TERMS["orientation"](stand)[0] == 0.0     # Table II: sit = stand
    assert TERMS["orientation_at_height"](sit)[0] > 0.9 * TERMS["orientation_at_height"](lying)[0] == 0.9
    assert TERMS["orientation_at_height"](stand)[0] == 0.0
    h = np.linspace(0.05, 0.7, 14)
    for tilt in (0.0, 0.5, 1.0, 1.4):     # rad from upright
        g = np.tile([np.sin(tilt), 0.0, -np.cos(tilt)], (len(h), 1))
        v = TERMS["orientation_at_height"](make_inputs(proj_gravity=g, height=h, h_cmd=np.full(len(h), 0.7)))
        assert np.all(np.diff(v) <= 1e-12) and np.all(v <= 1.0)
    assert "orientation_at_height" not in RewardTable().names     # not in Table II: off by default


def test_every_term_registered_and_weighted():
    assert set(TERMS) == set(TABLE_II) | set(EXTRA_TERMS) == set(CASES)
    assert len(TABLE_II) == 16 and not set(TABLE_II) & set(EXTRA_TERMS)


@pytest.mark.parametrize("name", sorted(CASES))
def test_term_on_crafted_state(name):
    kw, expected = CASES[name]
    assert np.isclose(TERMS[name](make_inputs(**kw))[0], expected, rtol=1e-3)


def test_weights_per_stage_and_dt():
    table = RewardTable(dt=0.02)
    x = make_inputs(proj_gravity=np.array([[0.6, 0.0, -0.8]]), terminated=np.array([True]))
    for stage, (w_or, w_te) in enumerate(((-2.6, -200), (-2.8, -100), (-10.0, -500))):
        _, terms = table.compute(x, np.array([stage]))
        assert np.isclose(terms["orientation"][0], w_or * 0.6 * 0.02)
        assert np.isclose(terms["termination"][0], w_te * 0.02)
    _, t0 = table.compute(make_inputs(lin_vel_body=np.array([[0.8, 0, 0]])), np.array([0]))
    assert t0["lin_vel"][0] == 0.0          # inactive in r^u
    _, t2 = table.compute(make_inputs(), np.array([2]))
    assert np.isclose(t2["lin_vel"][0], 7.0 * 0.02) and t2["wheel_force"][0] == 0.0


def test_pose_mask_turns_a_term_off_in_other_poses():
    table = RewardTable(dt=0.02, pose_masks={"orientation": np.array([True, False, False, False])})
    x = make_inputs(proj_gravity=np.array([[0.6, 0.0, -0.8]]))
    plain_total, plain = RewardTable(dt=0.02).compute(x, np.array([0]))
    kept_total, kept = table.compute(x, np.array([0]), np.array([0]))       # pose 0: the mask keeps it
    off_total, off = table.compute(x, np.array([0]), np.array([1]))         # pose 1: off
    assert np.isclose(kept["orientation"][0], -2.6 * 0.6 * 0.02) and off["orientation"][0] == 0.0
    np.testing.assert_allclose(kept_total, plain_total, rtol=1e-12)
    np.testing.assert_allclose(off_total, plain_total - plain["orientation"], rtol=1e-12)
    with pytest.raises(ValueError, match="orientation need the episodes' poses"):
        table.compute(x, np.array([0]))


def test_stage_schedule_two_thirds_rule():
    s = StageSchedule((0.4, 0.6, 0.75), force_gate=95.0, smoothing=1.0)   # no smoothing
    assert s.stage == 0 and s.h_cmd == 0.4
    assert s.update(0.60, 0.0, 300.0) == 0          # not above 2/3 yet
    assert s.update(0.70, 0.9, 300.0) == 1          # one stage at a time
    assert s.h_cmd == 0.6
    assert s.update(0.9, 0.8, 120.0) == 1          # force gate: mean force must be < 0.35 m g
    assert s.update(0.9, 0.8, 50.0) == 2 and s.h_cmd == 0.75
    assert s.update(0.0, 0.0, 400.0) == 2          # monotone by default
    r = StageSchedule((0.4, 0.6, 0.75), force_gate=95.0, allow_regression=True, smoothing=1.0)
    r.update(0.9, 0.0, 0.0)
    assert r.update(0.1, 0.0, 0.0) == 0
    single = StageSchedule((0.4, 0.6, 0.75), 95.0, single_stage=2)
    assert single.stage == 2 and single.update(0, 0, 0) == 2


def test_unknown_term():
    with pytest.raises(ValueError, match="valid choices"):
        RewardTable({"speed": (1, 1, 1)})


def test_stage_schedule_smooths_over_rollouts():
    s = StageSchedule((0.4, 0.6, 0.75), force_gate=95.0)
    assert s.update(1.0, 1.0, 0.0) == 0            # one good rollout is not enough
    for _ in range(5):
        s.update(1.0, 1.0, 0.0)
    assert s.stage == 0                             # EMA 1 - 0.9^6 = 0.47 < 2/3
    for _ in range(6):
        s.update(1.0, 1.0, 0.0)
    assert s.stage >= 1


def test_stage_zero_force_gate():
    s = StageSchedule((0.4, 0.6, 0.75), force_gate=95.0, smoothing=1.0, force_gate_stage1=163.0)
    assert s.update(0.9, 0.9, 200.0) == 0          # floated above h1 by the assist: stays in r^u
    assert s.update(0.9, 0.9, 150.0) == 1
