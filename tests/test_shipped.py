"""The shipped checkpoints: weights-only, loadable, and doing what the README says."""
from pathlib import Path

import pytest

from ftsr_bench import checkpoint
from ftsr_bench.evaluate import evaluate_checkpoint

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "checkpoints" / "ftsr_wheeled_biped.pt"


def _sample(ckpt, backend, terrain):
    """The protocol on 32 episodes of seed 4242, not one of the README's seeds (777, 31337, 1234)."""
    return evaluate_checkpoint(ckpt, backend, terrain, episodes=32, seed=4242, num_envs=32)


def test_shipped_ftsr_gets_up_unassisted():
    """README: 96.5 % of 200 episodes (flat, MuJoCo, seed 777, the paper's contact rules). 32
    episodes on another seed must clear a floor well below that (binomial spread at n = 32 and
    p = 0.95 is about +-4 %)."""
    d, task_cfg, _ = checkpoint.load(SHIPPED)
    assert "optimizer" not in d["state"] and task_cfg.robot == "wheeled_biped"   # weights and config only
    r = _sample(SHIPPED, "mujoco", "flat")
    assert r["method"] == "ftsr" and r["episodes"] == 32
    assert r["success_rate"] >= 80.0, r
    assert all(v >= 50.0 for v in r["per_pose_success"].values()), r   # every pose, not a favourite
    # every failure is either a rise that was not held or no rise at all
    assert abs(r["success_rate"] - (r["rose_rate"] - r["fell_after_rising_rate"])) < 1e-9, r
    assert r["fall_time_s"] is None or 0.0 < r["fall_time_s"] <= 10.0, r


@pytest.mark.parametrize("backend,terrain", [("mujoco", "slope"), ("pybullet", "flat")])
def test_shipped_ftsr_on_slopes_and_in_the_other_simulator(backend, terrain):
    """README: 87.5 % on slopes (MuJoCo) and 82.0 % in PyBullet (trained in MuJoCo only; 85.0 %
    with the per-client backend), 200 episodes, seed 777. 32 episodes on another seed: floors of 65 %, ~3 binomial sigmas below."""
    r = _sample(SHIPPED, backend, terrain)
    assert r["success_rate"] >= 65.0, r
    if terrain == "slope":   # every difficulty level met, reported by level
        assert sorted(r["per_level_success"]) == ["1", "2", "3", "4"], r


ONE_COMMAND = ROOT / "checkpoints" / "ftsr_one_command_flat_s12.pt"


def test_one_command_flat_policy_gets_up_on_flat_ground_in_both_simulators():
    """README: the one command's policy (seed 12, flat ground only, iteration 2,100) gets up in
    99.5 % of 200 MuJoCo episodes and 98.0 % in PyBullet (seed 777). 32 episodes on another seed:
    a floor of 85 % (the binomial sigma at n = 32 and p = 0.99 is ~2 points) in each, and every
    pose at least half the time."""
    d, task_cfg, ppo_cfg = checkpoint.load(ONE_COMMAND)
    assert "optimizer" not in d["state"] and task_cfg.terrain == "flat" and task_cfg.seed == 12
    assert ppo_cfg.desired_kl_unassisted == 0.005 and task_cfg.rise_starts == 0.3   # the one command's config
    for backend in ("mujoco", "pybullet"):
        r = _sample(ONE_COMMAND, backend, "flat")
        assert r["success_rate"] >= 85.0, (backend, r)
        assert all(v >= 50.0 for v in r["per_pose_success"].values()), (backend, r)


HOUR = ROOT / "checkpoints" / "ftsr_hour_flat_s12.pt"


def test_the_hour_policy_gets_up_on_flat_ground_in_both_simulators():
    """README: the 60-minute bar's policy (the one command with --assist-split-below 0.2, seed
    12, iteration 2,100 at 59.3 minutes of training) gets up in 100.0 % of 200 MuJoCo episodes and
    97.0 % in PyBullet (seed 777). 32 episodes on another seed: a floor of 85 % in each (the
    binomial sigma at n = 32 and p = 0.98 is ~2.5 points), and every pose at least half the time."""
    d, task_cfg, ppo_cfg = checkpoint.load(HOUR)
    assert "optimizer" not in d["state"] and d["state"]["iteration"] == 2100
    assert task_cfg.assist_split_below == 0.2 and task_cfg.seed == 12 and ppo_cfg.desired_kl_unassisted == 0.005
    for backend in ("mujoco", "pybullet"):
        r = _sample(HOUR, backend, "flat")
        assert r["success_rate"] >= 85.0, (backend, r)
        assert all(v >= 50.0 for v in r["per_pose_success"].values()), (backend, r)


ONE_COMMAND_SLOPE = ROOT / "checkpoints" / "ftsr_one_command_slope_s12.pt"


def test_one_command_policy_after_its_slope_continuation_gets_up_on_slopes():
    """README: the one command's policy continued 1,000 iterations on slopes gets up in 88.5 % of
    200 slope episodes (seed 777; 91.5 % on seed 31337), where before the continuation it got up
    in 13.5 %. 32 episodes on another seed: a floor of 65 % (~4 binomial sigmas below 88 % at
    n = 32), and every difficulty level met."""
    d, task_cfg, _ = checkpoint.load(ONE_COMMAND_SLOPE)
    assert "optimizer" not in d["state"] and task_cfg.terrain == "slope"
    r = _sample(ONE_COMMAND_SLOPE, "mujoco", "slope")
    assert r["success_rate"] >= 65.0, r
    assert sorted(r["per_level_success"]) == ["1", "2", "3", "4"], r


TERRAIN_STAGE = ROOT / "checkpoints" / "ftsr_terrain_stage_s12.pt"


def test_the_terrain_stage_policy_gets_up_on_steps_and_in_pybullet():
    """README: the default recipe's terrain stage (from the hour policy, 1,900 iterations on slopes
    and steps) gets up in 85.5 % of 200 step episodes and 99.0 % on PyBullet's flat ground (seed
    777). 32 episodes on another seed: floors of 60 % on steps (~4 binomial sigmas below 85 % at
    n = 32) and 85 % in PyBullet, every step level met."""
    d, task_cfg, _ = checkpoint.load(TERRAIN_STAGE)
    assert "optimizer" not in d["state"] and task_cfg.terrain == "slope+steps" and task_cfg.force.adapt_start == 0.0
    r = _sample(TERRAIN_STAGE, "mujoco", "steps")
    assert r["success_rate"] >= 60.0, r
    assert sorted(r["per_level_success"]) == ["1", "2", "3", "4"], r
    r = _sample(TERRAIN_STAGE, "pybullet", "flat")
    assert r["success_rate"] >= 85.0, r
