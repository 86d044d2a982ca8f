"""`ftsr-bench` command line. Bad input ends with a one-line error and exit code 2."""
from __future__ import annotations

import argparse
import dataclasses
import json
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


def _std_values(s):
    """--reset-std: one std for every joint or one per joint (comma-separated), each in 0.05..2.0."""
    one = _range("reset-std", 0.05, 2.0, float)
    vals = tuple(one(v) for v in s.split(","))
    return vals[0] if len(vals) == 1 else vals


def _terrain(s):
    from .terrain import terrain_types
    try:
        terrain_types(s)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return s


def _backends(s):
    from backends import BACKENDS

    from .train import valid_eval_backends
    names = tuple(s.split(","))
    if not valid_eval_backends(names):
        raise argparse.ArgumentTypeError(f"invalid eval-backends {s!r}; valid: distinct names among "
                                         f"{', '.join(BACKENDS)}, comma-separated")
    return names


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
        # one line, exit code 2
        sys.stderr.write(f"ftsr-bench: error: {message.splitlines()[0]}\n")
        sys.exit(2)


def build_parser():
    from backends import BACKENDS
    from robots import ROBOTS

    from .config import ASSIST_OBSERVERS, EPISODE_SUCCESS_RULES, FRICTION_COMBINE, POSES, RESTITUTION_COMBINE, TaskConfig
    from .evaluate import EVAL_FRICTION_COMBINE, EVAL_RESTITUTION_COMBINE
    from .force import ADAPT_STATISTICS, ASSIST_FORMS, FORCE_SCHEDULES, WITHDRAW_MODES
    from .learn.config import IMITATION_POSE_DRAWS, NETWORK_PRESETS, SYMMETRIES, UPDATE_PRECISIONS
    from .rise_starts import RISE_START_DRAWS
    from .terrain import TERRAIN_NAMES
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

    t = sub.add_parser("train", help="train a method")
    t.add_argument("--method", type=_choice("method", tuple(baselines.METHODS)), default="ftsr",
                   help="FTSR or a compared method (README, \"Methods\")")
    t.add_argument("--robot", **robot)
    t.add_argument("--backend", **backend)
    t.add_argument("--terrain", **{**terrain, "default": "mixed"})
    t.add_argument("--num-envs", type=_range("num-envs", 1, 65536), default=512,
                   help="parallel training envs (an iteration collects --num-steps steps of each)")
    t.add_argument("--iterations", type=_range("iterations", 1, 1_000_000), default=800,
                   help="PPO iterations (rollout + update) in all, counting those of a resumed run")
    t.add_argument("--t-tag", type=_range("t-tag", 1, 1_000_000), default=None,
                   help="iteration at which assistance ends (default 3/8 of --iterations)")
    t.add_argument("--f-max-mg", type=_range("f-max-mg", 0.0, 5.0, float), default=1.47,
                   help="F_max of Eq. 4 in units of the robot's weight (default 1.47 m g)")
    t.add_argument("--force-schedule", type=_choice("force-schedule", FORCE_SCHEDULES), default="time",
                   help="time: s = 1 - it / t_tag (paper); adaptive: s lowered only while the policy succeeds")
    t.add_argument("--force-scale-start", type=_range("force-scale-start", 0.0, 1.0, float), default=1.0,
                   help="adaptive schedule: initial s (e.g. when continuing from an assisted policy)")
    t.add_argument("--adapt-band", type=_band, default=(0.3, 0.5), metavar="LOW,HIGH",
                   help="adaptive schedule: raise s below LOW, lower it above HIGH (of the --adapt-statistic, smoothed)")
    t.add_argument("--adapt-stall", type=_range("adapt-stall", 0, 100000), default=0, metavar="N",
                   help="adaptive schedule: when the band has held s (statistic >= LOW) for N iterations without "
                        "a new low, s <- s x --adapt-stall-factor, kept as a ceiling, fresh optimizers (0 = off)")
    t.add_argument("--adapt-stall-factor", type=_range("adapt-stall-factor", 0.01, 0.99, float), default=0.5,
                   help="the stall step's factor on s (default 0.5)")
    t.add_argument("--adapt-stall-ceiling", action=argparse.BooleanOptionalAction, default=True,
                   help="keep the stepped s as a ceiling the band cannot raise s above (default); "
                        "--no-adapt-stall-ceiling lets the band give the help back")
    t.add_argument("--adapt-giveback", type=_range("adapt-giveback", 0.0, 1.0, float), default=1.0, metavar="M",
                   help="adaptive schedule: the band may raise s at most M above the lowest s it has reached "
                        "(default 1 = no limit)")
    t.add_argument("--pose-curriculum", action="store_true",
                   help="sample the fallen poses the policy still fails more often (weights 1 - success + 0.2)")
    t.add_argument("--assist-dropout", type=_range("assist-dropout", 0.0, 1.0, float), default=0.0,
                   help="fraction of training episodes with no assistance at all")
    t.add_argument("--force-withdraw", type=_choice("force-withdraw", WITHDRAW_MODES), default="scale",
                   help="what the time factor s withdraws: scale (Eq. 4) or height (the height the help reaches)")
    t.add_argument("--assist-form", type=_choice("assist-form", ASSIST_FORMS), default="wrench",
                   help="the help: wrench (Eq. 4's force and torque at the base) or lift (reduced gravity: "
                        "s x --lift-max of every body's weight cancelled at its CoM)")
    t.add_argument("--lift-max", type=_range("lift-max", 0.05, 1.0, float), default=0.8,
                   help="with --assist-form lift: the fraction of the weight cancelled at s = 1 (default 0.8)")
    t.add_argument("--assist-spread", type=_range("assist-spread", 0.0, 1.0, float), default=0.0,
                   help="each assisted episode gets its own time factor max(0, s - SPREAD v), v ~ U(0, 1)")
    t.add_argument("--assist-per-pose", action="store_true",
                   help="one adaptive s per fallen pose, each lowered or raised by --adapt-band on that pose's "
                        "assisted episodes (needs --force-schedule adaptive --adapt-statistic episode_success)")
    t.add_argument("--assist-split-below", type=_range("assist-split-below", 0.0, 1.0, float), default=None,
                   metavar="S",
                   help="one adaptive s for all poses until it first falls to S or below, then one per pose, "
                        "each starting from it, as --assist-per-pose from then on (needs --force-schedule "
                        "adaptive --adapt-statistic episode_success, not with --assist-per-pose; default: no split)")
    t.add_argument("--assist-motor-speed", type=_range("assist-motor-speed", 0.0, 100.0, float), default=0.0,
                   metavar="K", help="motor headroom as help: each assisted episode's no-load motor speeds "
                                     "x (1 + K s_ep), so the torque-speed droop returns as the help comes off")
    t.add_argument("--rise-starts", type=_range("rise-starts", 0.0, 1.0, float), default=0.0, metavar="F",
                   help="fraction of resets that start from a state recorded part-way up an earlier rise of the "
                        "training (unassisted, no unactuated window; flat terrain only; 0 = off)")
    t.add_argument("--rise-start-capacity", type=_range("rise-start-capacity", 1, 10_000_000), default=5000,
                   metavar="N", help="recorded rise states kept (FIFO, default 5000)")
    t.add_argument("--rise-start-draw", type=_choice("rise-start-draw", RISE_START_DRAWS), default="uniform",
                   help="how a rise start's state is drawn: uniform over the bank, frontier (a reverse "
                        "curriculum: start heights the policy gets up from about half the time drawn most), or "
                        "stratified (every start-height bin alike)")
    t.add_argument("--rise-start-mirror", action="store_true",
                   help="each recorded rise also enters the bank as its mirror image (left <-> right)")
    t.add_argument("--rise-start-help-share", type=_range("rise-start-help-share", 0.01, 1.0, float), default=1.0,
                   metavar="Q", help="only the rises of unassisted episodes and of the lowest-help share Q of "
                                     "--assist-spread enter the bank (default 1: every rise)")
    t.add_argument("--episode-success", type=_choice("episode-success", EPISODE_SUCCESS_RULES),
                   default="end_height",
                   help="when a training episode counts as a success (the episode_success band, the pose "
                        "curriculum, rise-start outcomes, logged success): end_height (base above the success "
                        "height at the episode's end) or rose_and_held (the evaluation's rule: rose above it "
                        "and never fell below the fall height afterwards)")
    t.add_argument("--assist-observed", type=_choice("assist-observed", ASSIST_OBSERVERS), default="teacher",
                   help="who sees the applied assist wrench: teacher (its privileged input, the paper) or "
                        "critic (the critic state instead; the actor cannot tell how much help it gets)")
    t.add_argument("--adapt-statistic", type=_choice("adapt-statistic", ADAPT_STATISTICS),
                   default="frac_above_h2", help="what --adapt-band applies to: frac_above_h2 (actuated env-steps above h2, all envs), episode_success (assisted episodes of the rollout that succeeded, by --episode-success) or assisted_frac_above_h2 (the first over assisted episodes only)")
    t.add_argument("--stage-heights", type=_heights, default=None, metavar="H1,H2,H3",
                   help="the stage target heights and the 2/3 rule's thresholds, m (default: the robot's; "
                        "wheeled_biped 0.40,0.60,0.75)")
    t.add_argument("--reward-weight", dest="reward_weights", type=_reward_row, action="append", default=[],
                   metavar="TERM=W0,W1,W2", help="replace Table II's row of TERM, or weigh a term outside it "
                                                 "(height_floor): its weight in stages 0, 1, 2 ('off' = inactive "
                                                 "there); repeat for more terms")
    t.add_argument("--reward-poses", dest="reward_poses", type=_reward_poses, action="append", default=[],
                   metavar="TERM=POSE[,POSE...]", help="TERM counts only in episodes that started from these "
                                                        "fallen poses (0 elsewhere); repeat for more terms")
    t.add_argument("--initial-stage", type=_range("initial-stage", 0, 2), default=0,
                   help="stage the reward schedule starts in (when continuing a staged run with --init-from)")
    t.add_argument("--episode-s", type=_range("episode-s", 1.0, 600.0, float), default=None,
                   help="training episode length (default 20 s; the lying-idle limit stays 10 s)")
    t.add_argument("--friction-combine", type=_choice("friction-combine", FRICTION_COMBINE), default="average",
                   help="DR contact friction: average = (mu + 1) / 2 as the paper's IsaacGym; robot = mu")
    t.add_argument("--restitution-combine", type=_choice("restitution-combine", RESTITUTION_COMBINE), default="average",
                   help="DR contact restitution: average = e / 2 as the paper's IsaacGym (ground 0); robot = e")
    t.add_argument("--seed", type=_range("seed", 0, 2**31 - 1), default=0,
                   help="seed of the networks' initialization, the resets and the domain randomization")
    t.add_argument("--network", type=_choice("network", tuple(NETWORK_PRESETS)), default="cpu",
                   help="hidden layers (actor and critics; encoders): " + "; ".join(
                       f"{k} = {','.join(map(str, a))}; {','.join(map(str, e))}" for k, (a, e) in NETWORK_PRESETS.items())
                   + " (paper: Table I's)")
    t.add_argument("--device", type=_choice("device", ("cpu", "cuda")), default="cpu",
                   help="torch device of the learner (cuda needs a CUDA build of torch and a GPU)")
    t.add_argument("--update-precision", type=_choice("update-precision", UPDATE_PRECISIONS),
                   default="float32", help="matmul precision of the PPO update (bfloat16: faster on AVX512-BF16 CPUs)")
    t.add_argument("--compile-update", action="store_true",
                   help="torch.compile the PPO minibatch losses (needs a C++ compiler; ~12-20 s to compile once)")
    t.add_argument("--entropy-coef", type=_range("entropy-coef", 0.0, 1.0, float), default=None,
                   help="entropy bonus weight (default: the method preset's, 0.01)")
    t.add_argument("--learning-rate", type=_range("learning-rate", 1e-7, 1.0, float), default=None,
                   help="initial learning rate (default 1e-3; the adaptive-KL rule moves it)")
    t.add_argument("--desired-kl", type=_range("desired-kl", 1e-4, 1.0, float), default=None,
                   help="the adaptive-KL rule's target per update (default 0.01, rsl_rl's): the "
                        "learning rate falls above twice it and rises below half")
    t.add_argument("--desired-kl-unassisted", type=_range("desired-kl-unassisted", 1e-4, 1.0, float), default=None,
                   help="the KL target while the help is off (force scale s = 0; from the start without force "
                        "guidance), e.g. 0.005 after a 0.02 target (default: --desired-kl throughout)")
    t.add_argument("--max-std", type=_range("max-std", 0.05, 7.0, float), default=None,
                   help="cap on the policy std (log std projected after every optimizer step; default none)")
    t.add_argument("--num-steps", type=_range("num-steps", 1, 10000), default=None,
                   help="rollout steps per env per iteration (default 24, rsl_rl's: 0.48 s of 50 Hz control); "
                        "an iteration's samples are --num-envs x this")
    t.add_argument("--ppo-epochs", type=_range("ppo-epochs", 1, 50), default=None,
                   help="PPO passes over each rollout, each in 4 minibatches (default 5, rsl_rl's; 3 measured no "
                        "faster per minute in training, docs/sixty_minute_attempts.md)")
    t.add_argument("--student-epochs", type=_range("student-epochs", 1, 50), default=None,
                   help="passes of the student encoder's regression after each update (default 5)")
    t.add_argument("--critic-warmup", type=_range("critic-warmup", 0, 100000), default=0, metavar="N",
                   help="the first N iterations fit the critics only (actor, std and learning rate held), for a "
                        "warm start whose critics are fresh or fitted to another task (from walk_pretrain the shared critic "
                        "is fresh: the source has one unshared critic); it does not remove the first actor "
                        "update's KL spike, --learning-rate 1e-4 does (README \"Decisions\"; default 0, off)")
    t.add_argument("--symmetry", type=_choice("symmetry", SYMMETRIES), default="none",
                   help="augment: left-right symmetry in the update: a mirror loss on the actor's mean and the "
                        "mirrored samples in the critics' and the student encoder's regressions (~2x the update "
                        "time; default none)")
    t.add_argument("--symmetry-coef", type=_range("symmetry-coef", 0.0, 100.0, float), default=1.0,
                   help="with --symmetry augment: weight of the mirror loss (default 1)")
    t.add_argument("--self-imitation", type=_range("self-imitation", 0.0, 100.0, float), default=0.0, metavar="COEF",
                   help="self-imitation: the actor is also pulled (weight COEF) toward its actions in the training "
                        "episodes that got up unassisted (default 0 = off)")
    t.add_argument("--self-imitation-max-scale", type=_range("self-imitation-max-scale", 0.0, 1.0, float),
                   default=0.0, metavar="S",
                   help="with --self-imitation: episodes whose help level s_ep was at most S count too (default 0)")
    t.add_argument("--self-imitation-per-pose", action="store_true",
                   help="with --self-imitation: one replay per fallen pose (capacity / 4 each), minibatches draw "
                        "from them equally, so the commonest rise does not crowd out the others")
    t.add_argument("--self-imitation-pose-draw", type=_choice("self-imitation-pose-draw", IMITATION_POSE_DRAWS),
                   default="equal",
                   help="with --self-imitation-per-pose: 'equal' shares per pose (default) or 'size' "
                        "(uniform over all kept samples: only the per-pose capacity differs from one replay)")
    t.add_argument("--out", default=None,
                   help="run folder: checkpoints, config.json, progress.csv, eval.csv, TensorBoard "
                        "(default runs/METHOD_ROBOT_BACKEND_sSEED)")
    t.add_argument("--resume", action="store_true",
                   help="continue the run in OUT from its checkpoint_last.pt exactly (weights, optimizers, "
                        "schedules, the envs' state; the run's saved configuration is kept)")
    t.add_argument("--init-from", default=None, metavar="CHECKPOINT",
                   help="start from this checkpoint's weights (a warm start; tensors that do not fit keep their "
                        "fresh initialization), with fresh optimizers and schedules")
    t.add_argument("--reset-std", type=_std_values, default=None,
                   help="with --init-from: start the policy std at this value instead of the source's; "
                        "one value for every joint, or one per joint in the action order, comma-separated "
                        "(e.g. 0.9,0.3,0.3,0.3,0.9,0.3,0.3,0.3: the wheeled biped's hips, whose action "
                        "scale is a third of the femur's, explored as far in radians)")
    t.add_argument("--checkpoint-every", type=_range("checkpoint-every", 1, 100000), default=25,
                   help="write OUT/checkpoint_last.pt every N iterations (and at the end)")
    t.add_argument("--keep-every", type=_range("keep-every", 1, 100000), default=50,
                   help="also keep OUT/checkpoint_NNNNN.pt every N iterations (where a checkpoint is written)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar (for logs)")
    t.add_argument("--eval-every", type=_range("eval-every", 0, 100000), default=0,
                   help="run the evaluation protocol (no assist, all four poses, --eval-terrain) on the current policy "
                        "every N iterations into OUT/eval.csv, with the training minutes so far (0 = off)")
    t.add_argument("--eval-episodes", type=_range("eval-episodes", 1, 100000), default=100,
                   help="episodes of each --eval-every evaluation")
    t.add_argument("--eval-seed", type=_range("eval-seed", 0, 2**31 - 1), default=1234,
                   help="seed of the --eval-every evaluations (the same episodes each time)")
    t.add_argument("--eval-terrain", type=_terrain, default="flat",
                   help="terrain of the --eval-every evaluations (default flat, the headline figure)")
    t.add_argument("--eval-backends", type=_backends, default=None, metavar="B[,B]",
                   help="backends of the --eval-every evaluations, one eval.csv row each (default: the training "
                        "backend; mujoco,pybullet adds the sim-to-sim figure over training)")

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
                   help="also write the result (printed as JSON) to this file")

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

    cm = sub.add_parser("compare", help="methods x backends x terrains x seeds")
    cm.add_argument("--methods", default="ftsr,no_force", metavar="M[,M...]",
                   help=f"distinct methods, comma-separated, of {', '.join(baselines.METHODS)}")
    cm.add_argument("--backends", default="mujoco", metavar="B[,B]",
                   help=f"distinct training backends, comma-separated, of {', '.join(BACKENDS)} (each cell is "
                        "evaluated on every backend)")
    cm.add_argument("--terrains", default="flat", metavar="T[,T...]",
                   help=f"distinct terrains, comma-separated, of {', '.join(TERRAIN_NAMES)}")
    cm.add_argument("--seeds", type=_range("seeds", 1, 100), default=1, help="seeds 0..N-1 of every cell")
    cm.add_argument("--iterations", type=_range("iterations", 1, 1_000_000), default=100,
                   help="training iterations of every cell")
    cm.add_argument("--num-envs", type=_range("num-envs", 1, 65536), default=256,
                   help="training envs of every cell")
    cm.add_argument("--episodes", type=_range("episodes", 1, 100000), default=64,
                   help="evaluation episodes of every cell on every backend")
    cm.add_argument("--robot", **robot)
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


def _band(text):
    try:
        lo, hi = (float(v) for v in text.split(","))
        ok = 0 <= lo <= hi <= 1
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"invalid adapt-band {text!r}; valid: LOW,HIGH with 0 <= LOW <= HIGH <= 1")
    return lo, hi


def _heights(text):
    try:
        h = tuple(float(v) for v in text.split(","))
        ok = len(h) == 3 and 0 < h[0] < h[1] < h[2] <= 2.0
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"invalid stage-heights {text!r}; valid: H1,H2,H3 in metres with "
                                         "0 < H1 < H2 < H3 <= 2")
    return h


def _reward_row(text):
    from .rewards import TERMS
    term, _, ws = text.partition("=")
    try:
        w = tuple(None if v.strip() == "off" else float(v) for v in ws.split(","))
        ok = term in TERMS and len(w) == 3 and all(v is None or abs(v) < float("inf") for v in w)
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"invalid reward-weight {text!r}; valid: TERM=W0,W1,W2 with TERM one of "
                                         f"{', '.join(TERMS)} and each W a number or 'off'")
    return (term,) + w


def _reward_poses(text):
    from .config import POSES
    from .rewards import TERMS
    term, _, ps = text.partition("=")
    poses = tuple(p.strip() for p in ps.split(","))
    if not (term in TERMS and poses and set(poses) <= set(POSES) and len(set(poses)) == len(poses)):
        raise argparse.ArgumentTypeError(f"invalid reward-poses {text!r}; valid: TERM=POSE[,POSE...] with TERM one "
                                         f"of {', '.join(TERMS)} and distinct poses of {', '.join(POSES)}")
    return (term, poses)


def train_options(args):
    """The TrainOptions of parsed `train` arguments (each field has a flag of the same name)."""
    from .train import TrainOptions
    vals = {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainOptions)}
    # a repeated flag (action="append") collects a list; the options hold tuples
    return TrainOptions(**{k: tuple(v) if isinstance(v, list) else v for k, v in vals.items()})


def train_from_args(args, adjust_task=None):
    """`ftsr-bench train` from its parsed arguments; `adjust_task` (TaskConfig -> TaskConfig), if
    given, changes the task before training (diagnostics such as scripts/prototype_conditions.py)."""
    import baselines

    from .train import configs_for, train
    method = baselines.get(args.method)
    task_cfg, ppo_cfg = configs_for(method, args.robot, args.backend, args.terrain, args.num_envs,
                                    args.iterations, args.seed, train_options(args))
    if adjust_task is not None:
        task_cfg = adjust_task(task_cfg)
    out = args.out or f"runs/{args.method}_{args.robot}_{args.backend}_s{args.seed}"
    return train(method, task_cfg, ppo_cfg, args.iterations, Path(out), args.seed, args.resume, args.init_from,
                 args.checkpoint_every, args.keep_every, progress=not args.no_progress, reset_std=args.reset_std,
                 eval_every=args.eval_every, eval_episodes=args.eval_episodes, eval_seed=args.eval_seed,
                 eval_terrain=args.eval_terrain, eval_backends=args.eval_backends,
                 cli_args={k: v for k, v in vars(args).items() if k != "cmd"})


def _dispatch(args):
    if args.cmd == "train":
        train_from_args(args)
        return 0
    if args.cmd == "eval":
        from .evaluate import evaluate_checkpoint
        res = evaluate_checkpoint(args.checkpoint, args.backend, args.terrain, args.episodes, args.seed,
                                  pose=args.pose, command=args.command, num_envs=args.num_envs,
                                  standing=args.standing, friction_combine=args.friction_combine,
                                  restitution_combine=args.restitution_combine)
        print(json.dumps(res, indent=1))
        if args.json:
            write_json(args.json, res)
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
