"""The shipped checkpoints: weights-only, loadable, and doing what the README says."""
from pathlib import Path

from ftsr_bench import checkpoint
from ftsr_bench.evaluate import evaluate_checkpoint

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_ftsr_gets_up_unassisted():
    """README: ~94 % of 200 episodes (flat, MuJoCo, seed 777, the paper's friction rule). 32
    episodes on another seed must clear a floor well below that (binomial spread at n = 32 and
    p = 0.9 is about +-5 %)."""
    path = ROOT / "checkpoints" / "ftsr_wheeled_biped.pt"
    d, task_cfg, _ = checkpoint.load(path)
    assert "optimizer" not in d["state"] and task_cfg.robot == "wheeled_biped"   # weights and config only
    r = evaluate_checkpoint(path, "mujoco", "flat", episodes=32, seed=4242, num_envs=32)
    assert r["method"] == "ftsr" and r["episodes"] == 32
    assert r["success_rate"] >= 75.0, r
    assert all(v >= 50.0 for v in r["per_pose_success"].values()), r   # every pose, not a favourite
