"""Success of a checkpoint under a fixed assist scale s (diagnostic for the force schedule;
the evaluation protocol otherwise, flat MuJoCo, 128 episodes):
python scripts/assisted_eval.py CHECKPOINT [s ...] [--teacher] [--hide-help] [--no-droop]
    [--effort-scale F] [--t-max T]
--hide-help (with --teacher): the help acts but the teacher reads it as none (x_t's last six
slots, Eq. 4's force / F_max and torque / T_max, set to 0): how much of the rise under help is the
lift and how much is the teacher acting on what it observes of it.
--no-droop: motors without the torque-speed line (full effort at any speed); --effort-scale F:
every effort limit times F (what stronger motors would do with the same weights); --t-max T:
Eq. 4's righting-torque gain (N m / rad, the checkpoint's 10 by default; 0 = the vertical force
alone)."""
import argparse
import dataclasses
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import torch

import robots
from ftsr_bench.evaluate import evaluate, policy_from_checkpoint

p = argparse.ArgumentParser(prog="assisted_eval.py")
p.add_argument("checkpoint")
p.add_argument("scales", nargs="*", type=float, default=[1.0, 0.6, 0.4, 0.2, 0.0])
p.add_argument("--teacher", action="store_true")
p.add_argument("--hide-help", action="store_true")
p.add_argument("--no-droop", action="store_true")
p.add_argument("--effort-scale", type=float, default=1.0)
p.add_argument("--t-max", type=float, default=None)
args = p.parse_args()
ac, cfg, _, _ = policy_from_checkpoint(args.checkpoint)
if args.hide_help:
    why = ("needs --teacher" if not args.teacher else None if cfg.assist_observed == "teacher" else
           f"needs a checkpoint whose teacher observes the help (assist_observed 'teacher'; this one "
           f"{cfg.assist_observed!r})")
    if why:
        print(f"assisted_eval.py: --hide-help {why}", file=sys.stderr)
        sys.exit(2)
    act_mean = ac.act_mean

    def act_mean_without_help(g):
        g = dict(g)
        g["teacher"] = torch.cat([g["teacher"][:, :-6], torch.zeros_like(g["teacher"][:, -6:])], -1)
        return act_mean(g)
    ac.act_mean = act_mean_without_help
if args.t_max is not None:
    cfg = dataclasses.replace(cfg, force=dataclasses.replace(cfg.force, t_max=args.t_max))
spec = robots.get(cfg.robot)
motors = {}
if args.no_droop:
    motors.update(robots.droop_free(spec))
if args.effort_scale != 1.0:
    motors["effort_limit"] = tuple(e * args.effort_scale for e in spec.effort_limit)
label = ("teacher" if args.teacher else "student") + (" help hidden" if args.hide_help else "") + \
    (" no-droop" if args.no_droop else "")
if args.effort_scale != 1.0:
    label += f" effort x{args.effort_scale:g}"
if args.t_max is not None:
    label += f" t_max {cfg.force.t_max:g}"
with robots.overridden(cfg.robot, **motors):
    for s in args.scales:
        r = evaluate(ac, cfg, "mujoco", "flat", 128, 123, num_envs=128, as_teacher=args.teacher, assist_scale=s)
        print(f"{label} s={s:.2f} success {r['success_rate']:.0f} % ",
              {k: f"{v:.0f}" for k, v in r["per_pose_success"].items()}, flush=True)
