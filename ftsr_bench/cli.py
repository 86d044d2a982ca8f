"""`ftsr-bench` command line. Bad input ends with a one-line error and exit code 2."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .atomic import write_json

os.environ.setdefault("MUJOCO_GL", "egl")
# torch threads sleep instead of spinning when they wait: on a 2-core machine shared with
# MuJoCo threads (or a second job) spinning OpenMP workers slowed updates by 10x or more
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


class UsageError(Exception):
    pass


def _range(name, lo, hi, typ=int):
    def parse(s):
        try:
            v = typ(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {s!r} is not a number; valid: {lo}..{hi}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} {v} out of range; valid: {lo}..{hi}")
        return v
    parse.bounds = (lo, hi)   # HelpFormatter shows them in --help
    return parse


def _terrain(s):
    from backends.terrain import terrain_types
    try:
        terrain_types(s)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return s


def _choice(name, choices):
    def parse(s):
        if s not in choices:
            raise argparse.ArgumentTypeError(f"unknown {name} {s!r}; valid choices: {', '.join(choices)}")
        return s
    parse.choices = tuple(choices)   # Parser.add_argument shows them in --help
    return parse


def _file_path(flag):
    """An output file's path, refused up front if a directory stands there (the write would fail
    only at the end, after the work)."""
    def parse(s):
        if Path(s).is_dir():
            raise argparse.ArgumentTypeError(f"{flag} {s!r} is a directory; valid: a file path")
        return s
    return parse


class HelpFormatter(argparse.HelpFormatter):
    """A flag's help ends with its default (unless the help states it or there is none) and, for a
    number, its valid range."""

    def _get_help_string(self, action):
        text, d = action.help or "", action.default
        notes = []
        if not (not action.option_strings or d is None or d is False or d is argparse.SUPPRESS or d == []
                or "default" in text.lower()):
            notes.append("default: " + (",".join(map(str, d)) if isinstance(d, (tuple, list)) else str(d)))
        bounds = getattr(action.type, "bounds", None)
        if bounds is not None:
            notes.append(f"valid {bounds[0]}..{bounds[1]}")
        return text + (f" ({'; '.join(notes)})".replace("%", "%%") if notes else "")


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kw)

    def add_argument(self, *args, **kw):
        # a _choice type validates with its own one-line error; --help lists its choices
        choices = getattr(kw.get("type"), "choices", None)
        if choices and "metavar" not in kw:
            kw["metavar"] = "{" + ",".join(choices) + "}"
        return super().add_argument(*args, **kw)

    def error(self, message):
        # one line, exit code 2; a former option of `train` points to the setting that replaced it
        if message.startswith("unrecognized arguments: "):
            from .recipe import former_option_message
            hint = next((h for a in message.split(": ", 1)[1].split() if (h := former_option_message(a))), None)
            if hint is not None:
                message = hint
        sys.stderr.write(f"ftsr-bench: error: {message.splitlines()[0]}\n")
        sys.exit(2)


def recipe_flags(p):
    """The flags that choose a recipe and its everyday settings (`train`, `config show`): None
    where not given, so that the recipe's value stands (ftsr_bench.recipe)."""
    from backends import BACKENDS
    from robots import ROBOTS

    import baselines
    p.add_argument("--config", default=None, metavar="FILE",
                   help="a recipe: a TOML file (configs/) or any run's config.json")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="one setting by its dotted key, e.g. ppo.entropy_coef=0.002 (repeatable; "
                        "`ftsr-bench config keys` lists them)")
    p.add_argument("--method", type=_choice("method", tuple(baselines.METHODS)), default=None,
                   help="FTSR or a compared method (default: the recipe's, else ftsr)")
    p.add_argument("--seed", type=_range("seed", 0, 2**31 - 1), default=None, help="run.seed (default 0)")
    p.add_argument("--iterations", type=_range("iterations", 1, 1_000_000), default=None,
                   help="run.iterations: PPO iterations in all, counting a resumed run's (default 800)")
    p.add_argument("--num-envs", type=_range("num-envs", 1, 65536), default=None,
                   help="task.num_envs: parallel training envs (default 512)")
    p.add_argument("--robot", type=_choice("robot", ROBOTS), default=None, help="task.robot (default wheeled_biped)")
    p.add_argument("--backend", type=_choice("backend", BACKENDS), default=None, help="task.backend (default mujoco)")
    p.add_argument("--terrain", type=_terrain, default=None, help="task.terrain (default mixed)")
    p.add_argument("--init-from", default=None, metavar="CHECKPOINT",
                   help="run.init_from: start from this checkpoint's weights, with fresh optimizers and schedules")
    p.add_argument("--eval-every", type=_range("eval-every", 0, 100000), default=None,
                   help="run.eval_every: the evaluation protocol every N iterations into OUT/eval.csv (0 = off)")
    p.add_argument("--device", type=_choice("device", ("cpu", "cuda")), default=None, help="ppo.device (default cpu)")


def resolve_args(args):
    """The Recipe of parsed `train` / `config show` arguments."""
    from .recipe import EVERYDAY, resolve
    return resolve(args.config, args.sets, method=args.method,
                   **{name: getattr(args, name) for name in EVERYDAY})


def build_parser():
    from backends import BACKENDS
    from robots import ROBOTS

    from backends.terrain import TERRAIN_NAMES

    from .config import FRICTION_COMBINE, POSES, RESTITUTION_COMBINE, TaskConfig
    from .evaluate import EVAL_FRICTION_COMBINE, EVAL_RESTITUTION_COMBINE
    import baselines

    p = Parser(prog="ftsr-bench", description="Fall-recovery benchmark: FTSR and compared methods "
                                                "on MuJoCo and PyBullet, on a CPU.")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=Parser)
    robot = dict(type=_choice("robot", ROBOTS), default="wheeled_biped", help="robot model")
    backend = dict(type=_choice("backend", BACKENDS), default="mujoco", help="simulator")
    terrain = dict(type=_terrain, default="flat",
                   help=f"{', '.join(TERRAIN_NAMES)}, or distinct types joined by '+' (e.g. flat+slope)")

    d = sub.add_parser("demo", help="the main job: evaluate shipped checkpoints, render, report")
    d.add_argument("--out", default="runs/demo", help="folder of the report, the evaluations and the video")
    d.add_argument("--quick", action="store_true", help="smaller evaluation (for tests)")

    t = sub.add_parser("train", help="train a method from a recipe (README, \"Train\")", allow_abbrev=False,
                       description="Train a method. The settings come from the method preset, then --config, then "
                                   "--set, then the flags below; `ftsr-bench config show` prints them all, "
                                   "`ftsr-bench config keys` lists every key. Former options: docs/config.md.")
    recipe_flags(t)
    t.add_argument("--out", default=None,
                   help="run folder (default runs/METHOD_ROBOT_BACKEND_sSEED); one run writes it at a time")
    t.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its checkpoint_last.pt with its saved settings (a fresh "
                        "start if it has none)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar (for logs)")

    cf = sub.add_parser("config", help="show the resolved settings of a recipe, or list every key")
    cfs = cf.add_subparsers(dest="config_cmd", required=True, parser_class=Parser)
    show = cfs.add_parser("show", help="print the resolved recipe as TOML (which --config reads back)",
                          allow_abbrev=False)
    recipe_flags(show)
    show.add_argument("--out", type=_file_path("out"), default=None, metavar="PATH",
                      help="also write it to this file")
    cfs.add_parser("keys", help="every setting's key, type and default")

    fk = sub.add_parser("fork", help="branch a run at a kept checkpoint with settings changed, for `train --resume`")
    fk.add_argument("--checkpoint", required=True, help="the kept checkpoint to branch at (OUT/checkpoint_NNNNN.pt)")
    fk.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a task.* or ppo.* setting to change (repeatable)")
    fk.add_argument("--out", required=True, help="the new run folder (must not exist)")

    e = sub.add_parser("eval", help="evaluate a checkpoint (no assist, all four poses)")
    e.add_argument("--checkpoint", required=True, help="a checkpoint file of `ftsr-bench train`")
    e.add_argument("--backend", **backend)
    e.add_argument("--terrain", **terrain)
    e.add_argument("--episodes", type=_range("episodes", 1, 100000), default=200,
                   help="episodes in all, the four poses in equal numbers")
    e.add_argument("--seed", type=_range("seed", 0, 2**31 - 1), default=12345,
                   help="seed of the episodes: start states, terrain tiles, domain randomization")
    e.add_argument("--pose", type=_choice("pose", POSES), default=None,
                   help="only this fallen pose (default: all four)")
    e.add_argument("--command", type=_range("command", -2.0, 2.0, float), default=None,
                   help="moving variant: forward speed command (m/s) after standing")
    e.add_argument("--num-envs", type=_range("num-envs", 1, 4096), default=200,
                   help="episodes simulated at once; batch k is seeded SEED + 1000 k, so the episodes drawn "
                        "depend on it as on --seed")
    e.add_argument("--standing", action="store_true", help="start standing (balance test of a warm start)")
    e.add_argument("--friction-combine", type=_choice("friction-combine", FRICTION_COMBINE), default=EVAL_FRICTION_COMBINE,
                   help="contact friction from the DR table's mu ~ U(0.1, 1.7): average = (mu + 1) / 2 as the "
                        "paper's IsaacGym (default); robot = mu itself (harsher: down to 0.1)")
    e.add_argument("--restitution-combine", type=_choice("restitution-combine", RESTITUTION_COMBINE),
                   default=EVAL_RESTITUTION_COMBINE,
                   help="contact restitution from the DR table's e ~ U(0.3, 1.0): average = e / 2 as the "
                        "paper's IsaacGym (default); robot = e itself (PyBullet: up to perfectly elastic)")
    e.add_argument("--json", type=_file_path("json"), default=None, metavar="PATH",
                   help="also write the whole result as JSON to this file (stdout shows a table)")

    r = sub.add_parser("render", help="render a recovery video (WebM)")
    r.add_argument("--checkpoint", default=None,
                   help="the policy to play, unassisted (default: the passive robot, zero action)")
    r.add_argument("--backend", **backend)
    r.add_argument("--robot", **{**robot, "default": None,
                                 "help": "the robot of a passive render (default wheeled_biped); with --checkpoint, "
                                         "the checkpoint's"})
    r.add_argument("--terrain", **terrain)
    r.add_argument("--pose", type=_choice("pose", POSES), default="back", help="fallen pose at the start")
    levels = TaskConfig.__dataclass_fields__["terrain_levels"].default   # the rows every terrain has
    r.add_argument("--level", type=_range("level", 1, levels), default=1,
                   help=f"difficulty row of a one-type terrain to start on (1 = easiest, {levels} = hardest; "
                        f"slope {levels} = 20 deg)")
    r.add_argument("--seconds", type=_range("seconds", 0.5, 60.0, float), default=5.0,
                   help="simulated seconds of the video (25 frames per second)")
    r.add_argument("--seed", type=_range("seed", 0, 2**31 - 1), default=0,
                   help="seed of the episode's domain randomization and noise")
    r.add_argument("--width", type=_range("width", 64, 1920), default=480, help="frame width, pixels")
    r.add_argument("--height", type=_range("height", 64, 1080), default=360, help="frame height, pixels")
    r.add_argument("--out", type=_file_path("out"), required=True, help="the video file, ending in .webm (VP9)")

    b = sub.add_parser("bench-sim", help="simulator throughput: raw engine vs backend vs task")
    b.add_argument("--backend", **backend)
    b.add_argument("--robot", **robot)
    b.add_argument("--terrain", **terrain)
    b.add_argument("--num-envs", type=_range("num-envs", 1, 65536), default=256, help="parallel envs")
    b.add_argument("--steps", type=_range("steps", 10, 100000), default=200,
                   help="timed policy steps (20 ms each) per level")
    b.add_argument("--json", type=_file_path("json"), default=None, metavar="PATH",
                   help="also write the figures to this file")

    c = sub.add_parser("consistency", help="cross-backend consistency checks")
    c.add_argument("--robot", **robot)
    c.add_argument("--json", type=_file_path("json"), default=None, metavar="PATH",
                   help="also write every check's gap and tolerance to this file")

    x = sub.add_parser("export", help="export the student policy")
    x.add_argument("--checkpoint", required=True, help="a checkpoint file of `ftsr-bench train`")
    x.add_argument("--format", type=_choice("format", ("onnx", "torchscript")), default="torchscript",
                   help="onnx (a path ending in .onnx) or torchscript (.pt or .ts)")
    x.add_argument("--out", type=_file_path("out"), required=True, help="the exported file")

    cm = sub.add_parser("compare", help="the benchmark runner: methods x backends x seeds, each trained by its "
                                        "recipe and evaluated on every terrain in every simulator")
    cm.add_argument("--config", default=None, metavar="FILE",
                   help="a compare recipe: settings laid over every method's, and a [compare] table of the options "
                        "below (flags given win over it), e.g. configs/paper_table.toml")
    cm.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting laid over every method's recipe (as train --set), after --config's")
    cm.add_argument("--methods", default=None, metavar="M[,M...]",
                   help=f"distinct methods, comma-separated, of {', '.join(baselines.METHODS)} (default ftsr,no_force)")
    cm.add_argument("--backends", default=None, metavar="B[,B]",
                   help=f"distinct training backends, comma-separated, of {', '.join(BACKENDS)} (each cell is "
                        "evaluated on every backend; default mujoco)")
    cm.add_argument("--terrains", default=None, metavar="T[,T...]",
                   help=f"distinct terrains every cell is evaluated on, comma-separated, of {', '.join(TERRAIN_NAMES)} "
                        "(default flat,slope,steps; training terrain: the recipe's)")
    cm.add_argument("--seeds", type=_range("seeds", 1, 100), default=None, help="seeds 0..N-1 of every cell (default 1)")
    cm.add_argument("--iterations", type=_range("iterations", 1, 1_000_000), default=None,
                   help="training iterations of every cell (default: each method's recipe's)")
    cm.add_argument("--num-envs", type=_range("num-envs", 1, 65536), default=None,
                   help="training envs of every cell (default: the recipe's, 512)")
    cm.add_argument("--episodes", type=_range("episodes", 1, 100000), default=None,
                   help="protocol episodes of every evaluation (default 200)")
    cm.add_argument("--eval-seed", type=_range("eval-seed", 0, 2**31 - 1), default=None,
                   help="the protocol's seed (default 777)")
    cm.add_argument("--robot", type=robot["type"], default=None, help=robot.get("help"))
    cm.add_argument("--executor", type=_choice("executor", ("local", "ray")), default="local",
                   help="local: one worker process per core; ray: the cells as Ray tasks (pip install ray)")
    cm.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    cm.add_argument("--out", required=True,
                   help="the comparison's folder (cells/ and the table); a rerun reuses its finished cells")
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return _dispatch(args)
    except (ValueError, OSError, RuntimeError) as e:   # OSError: e.g. an output folder not writable
        first = next((line.strip() for line in str(e).splitlines() if line.strip()), type(e).__name__)
        sys.stderr.write(f"ftsr-bench: error: {first}\n")
        return 2


def train_from_args(args):
    """`ftsr-bench train` from its parsed arguments."""
    import baselines

    from .train import train
    r = resolve_args(args)
    method = baselines.get(r.method)
    out = args.out or f"runs/{r.method}_{r.task.robot}_{r.task.backend}_s{r.run.seed}"
    run = r.run
    return train(method, r.task, r.ppo, run.iterations, Path(out), run.seed, args.resume, run.init_from,
                 run.checkpoint_every, run.keep_every, progress=not args.no_progress, reset_std=run.reset_std,
                 eval_every=run.eval_every, eval_episodes=run.eval_episodes, eval_seed=run.eval_seed,
                 eval_terrain=run.eval_terrain, eval_backends=run.eval_backends,
                 cli_args={k: v for k, v in vars(args).items() if k != "cmd"}, stages=run.stages)


def _dispatch(args):
    if args.cmd == "train":
        train_from_args(args)
        return 0
    if args.cmd == "config":
        from .recipe import schema, to_toml, describe_type
        if args.config_cmd == "keys":
            for key, (hint, default) in schema().items():
                print(f"{key} = {default!r}  ({describe_type(hint)})")
            return 0
        text = to_toml(resolve_args(args))
        print(text, end="")
        if args.out:
            from .atomic import write_text
            write_text(args.out, text)
        return 0
    if args.cmd == "fork":
        from .fork import fork
        print(fork(args.checkpoint, args.out, args.sets))
        return 0
    if args.cmd == "eval":
        from .evaluate import evaluate_checkpoint
        res = evaluate_checkpoint(args.checkpoint, args.backend, args.terrain, args.episodes, args.seed,
                                  pose=args.pose, command=args.command, num_envs=args.num_envs,
                                  standing=args.standing, friction_combine=args.friction_combine,
                                  restitution_combine=args.restitution_combine)
        from .evaluate import format_result
        print(format_result(res))
        if args.json:
            write_json(args.json, res)
            print(f"wrote {args.json}")
        return 0
    if args.cmd == "bench-sim":
        from .bench import bench_sim, format_table
        res = bench_sim(args.backend, args.robot, args.num_envs, args.steps, args.terrain)
        print(format_table(res))
        if args.json:
            write_json(args.json, res)
        return 0
    if args.cmd == "render":
        from .video import render_episode
        path = render_episode(args.checkpoint, args.backend, args.pose, args.out, robot=args.robot,
                              terrain=args.terrain, seconds=args.seconds, seed=args.seed,
                              width=args.width, height=args.height, level=args.level)
        print(f"wrote {path}")
        return 0
    if args.cmd == "demo":
        from .demo import demo
        return demo(Path(args.out), quick=args.quick)
    if args.cmd == "consistency":
        from .consistency import run_checks, format_report
        res = run_checks(args.robot)
        print(format_report(res))
        if args.json:
            write_json(args.json, res)
        return 0 if all(r["passed"] for r in res["checks"]) else 1
    if args.cmd == "export":
        from .export import export, read_contract
        path = export(args.checkpoint, args.format, args.out)
        c = read_contract(path)
        shape = lambda v: "(N, " + str(v["shape"][1]) + ")"   # noqa: E731
        print(f"wrote {path}: obs {shape(c['inputs']['obs'])} + history {shape(c['inputs']['history'])} -> action "
              f"{shape(c['output']['action'])} at {c['policy_hz']} Hz; the inputs' layout, the joint order and law "
              f"are in the file (ftsr_bench.export.read_contract)")
        return 0
    if args.cmd == "compare":
        from .compare import compare
        return compare(args)
    raise UsageError(args.cmd)


if __name__ == "__main__":
    sys.exit(main())
