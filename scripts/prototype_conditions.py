"""The suite's learner on the conditions of docs/reference.md's throwaway prototype (the source of
issue 7's 60-minute bar): no domain randomization, fallen on the back or the front only, motors
without the torque-speed droop (the prototype had none: its rise was a < 0.5 s kip-up). A
diagnostic of what the bar's premise transfers to; not a training recipe. The motors changed
are the wheeled biped's (the robot of the bar).

Train (every `ftsr-bench train` flag after `--`; `--eval-every` rows are the full protocol with
the motors of this process, i.e. without the droop unless --keep-droop):
    python scripts/prototype_conditions.py train [--keep-dr] [--keep-droop] [--poses front+back] -- ARGS
Evaluate checkpoints on those conditions (deterministic student, 100 episodes per pose, seed 1234):
    python scripts/prototype_conditions.py eval [--keep-dr] [--keep-droop] [--poses P] CKPT...
"""
import argparse
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import robots


def _conditions(argv):
    p = argparse.ArgumentParser(prog="prototype_conditions.py")
    p.add_argument("mode", choices=("train", "eval"))
    p.add_argument("--keep-dr", action="store_true", help="keep the paper's DR table")
    p.add_argument("--keep-droop", action="store_true", help="keep the motors' torque-speed line")
    p.add_argument("--poses", default="front+back", help="fallen poses (joined by '+')")
    return p.parse_known_args(argv)


def main(argv=None):
    cond, rest = _conditions(sys.argv[1:] if argv is None else argv)
    if cond.keep_droop:
        return _run(cond, rest)
    with robots.overridden("wheeled_biped", **robots.droop_free(robots.get("wheeled_biped"))):
        return _run(cond, rest)


def _run(cond, rest):
    from ftsr_bench import cli
    from ftsr_bench.config import TaskConfig
    try:
        TaskConfig(pose=cond.poses)
    except ValueError as e:
        print(f"prototype_conditions.py: error: {e}", file=sys.stderr)
        return 2
    if cond.mode == "eval":
        from ftsr_bench.evaluate import evaluate, policy_from_checkpoint
        for ckpt in rest:
            ac, cfg, _, _ = policy_from_checkpoint(ckpt)
            per = {p: evaluate(ac, cfg, "mujoco", "flat", 100, 1234, pose=p, num_envs=100,
                               randomize=cond.keep_dr)["success_rate"] for p in cond.poses.split("+")}
            print(ckpt, f"{sum(per.values()) / len(per):.1f} %", per, flush=True)
        return 0
    args = cli.build_parser().parse_args(["train", *[a for a in rest if a != "--"],
                                          "--set", f'task.pose="{cond.poses}"',
                                          "--set", f"task.randomize={'true' if cond.keep_dr else 'false'}"])
    cli.train_from_args(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
