"""Success of a checkpoint under a fixed assist scale s (diagnostic for the force schedule;
the evaluation protocol otherwise, flat MuJoCo, 128 episodes):
python scripts/assisted_eval.py CHECKPOINT [s ...] [--teacher]"""
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
from ftsr_bench.evaluate import evaluate, policy_from_checkpoint

teacher = "--teacher" in sys.argv
args = [a for a in sys.argv[1:] if a != "--teacher"]
ac, cfg, _, _ = policy_from_checkpoint(args[0])
for s in [float(x) for x in args[1:]] or [1.0, 0.6, 0.4, 0.2, 0.0]:
    r = evaluate(ac, cfg, "mujoco", "flat", 128, 123, num_envs=128, as_teacher=teacher, assist_scale=s)
    print(f"{'teacher' if teacher else 'student'} s={s:.2f} success {r['success_rate']:.0f} % ",
          {p: f"{v:.0f}" for p, v in r["per_pose_success"].items()}, flush=True)
