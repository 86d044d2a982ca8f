"""Success of a checkpoint under a fixed assist scale s (diagnostic for the force schedule):
python scripts/assisted_eval.py CHECKPOINT [s ...] [--teacher]"""
import dataclasses
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import numpy as np

from ftsr_bench.config import POSES
from ftsr_bench.evaluate import EVAL_EPISODE_S, policy_from_checkpoint, run_policy
from ftsr_bench.metrics import EpisodeMetrics
from ftsr_bench.task import FallRecoveryTask

NE = 128
teacher = "--teacher" in sys.argv
args = [a for a in sys.argv[1:] if a != "--teacher"]
ac, cfg, _, _ = policy_from_checkpoint(args[0])
for s in [float(x) for x in args[1:]] or [1.0, 0.6, 0.4, 0.2, 0.0]:
    force = dataclasses.replace(cfg.force, schedule="adaptive", adapt_start=s)
    c = dataclasses.replace(cfg, terrain="flat", num_envs=NE, seed=123, episode_s=EVAL_EPISODE_S, pose=None,
                            balanced_poses=True, student_fraction=0.0 if teacher else 1.0, force=force, stagger_start=False)
    task = FallRecoveryTask(c)
    m = EpisodeMetrics(NE, task.leg_idx, task.spec.success_height, task.spec.fall_height,
                       unactuated_steps=task.unactuated_steps)
    run_policy(ac, task, task.max_steps, metrics=m, as_teacher=teacher)
    succ = m.result()["success"]
    idx = np.arange(NE)
    print(f"{'teacher' if teacher else 'student'} s={s:.2f} success {100 * succ.mean():.0f} % ",
          {p: f"{100 * succ[idx % 4 == i].mean():.0f}" for i, p in enumerate(POSES)}, flush=True)
    task.backend.close()
