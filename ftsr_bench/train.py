"""Training driver: method preset -> env + learner, progress bar, TensorBoard + CSV logs,
periodic atomic checkpoints, exact resume, warm start."""
from __future__ import annotations

import csv
import datetime
import hashlib
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import torch

import backends
import robots

from . import checkpoint
from .atomic import remove_stale_temporaries, write_csv, write_error, write_json
from .config import POSES, TaskConfig
from .envs import FallRecoveryVectorEnv
from .folder_lock import folder_lock, holder_command
from .force import ForceGuidanceConfig
from .learn.config import BF16_CPU_FLAGS, PPOConfig, cpu_bf16_matmul


def build(method, task_cfg: TaskConfig, ppo_cfg: PPOConfig, seed: int):
    env = FallRecoveryVectorEnv(task_cfg)
    from .learn import learner_class
    learner = learner_class(method.learner)(env, ppo_cfg, seed=seed)
    return env, learner


def restore(env, learner, d: dict):
    """Put a checkpoint's exact training state (`checkpoint.load`'s dict) into a `build`'s env and
    learner: the learner's weights, optimizer and RNG, the task's envs, help and buffers, and the
    observation the next rollout starts from."""
    learner.load_state_dict(d["state"])
    if "env_state" in d.get("extra", {}) and hasattr(env.task, "load_full_state"):
        env.task.load_full_state(d["extra"]["env_state"])
        learner.obs = learner._groups(None, {"groups": env.task.obs, "is_student": env.task.is_student})


def configs_for(method, robot, backend, terrain, num_envs, iterations, seed, settings: dict | None = None):
    """(TaskConfig, PPOConfig) of a method preset at this robot, size and length, with `settings`
    (dotted keys of the recipe schema, e.g. {"task.rise_starts": 0.3}) on top. What is derived
    here: F_max ~1.47 m g (400 N on the 27.7 kg wheeled biped), the force curriculum's start at
    0.6 m g, and the time schedule's t_tag at 3/8 of the iterations."""
    spec = robots.get(robot)
    mass = spec.total_mass or 35.0
    force = ForceGuidanceConfig(f_max=round(1.47 * mass * 9.81, 1), mu=8.0, t_max=10.0,
                                t_tag=max(1, int(round(iterations * 3 / 8))))
    from .force import ForceCurriculumConfig
    curriculum = ForceCurriculumConfig(f_start=round(0.6 * mass * 9.81, 1), success_height=spec.success_height)
    task_kw = dict(robot=robot, backend=backend, terrain=terrain, num_envs=num_envs, seed=seed,
                   force=force, curriculum=curriculum, stagger_start=True)
    # exploration noise std 0.5 (x action scale 0.6 rad on the leg pitch joints): with 1.0 the
    # PD-driven joint accelerations made Table II's dof_acc term the largest of all; the CPU
    # preset shares one critic trunk between the reward and cost values
    ppo_kw = dict(network="cpu", init_std=0.5, shared_critic=True)
    from .recipe import with_settings
    # the preset's settings under this call's arguments; `settings` over both
    preset = {k: v for k, v in method.settings.items()
              if k.startswith("ppo.") or (k.startswith("task.") and k[5:] not in task_kw)}
    task, ppo = TaskConfig(**task_kw), PPOConfig(**ppo_kw)
    if preset or settings:   # at once: a setting may make another's value valid (rise_starts and terrain)
        task, ppo = with_settings(task, ppo, {**preset, **(settings or {})})
    return task, ppo


def check_device(device: str):
    """A CUDA device on a torch without CUDA is refused before anything is written."""
    if device.startswith("cuda") and not torch.cuda.is_available():
        why = "this torch is built without CUDA" if torch.version.cuda is None else "no CUDA GPU is visible"
        raise ValueError(f"device {device!r} is not available ({why}); valid: cpu")


def _rows_up_to(path: Path, iteration: int):
    """A log's header and its rows up to `iteration` (a resume re-runs the later ones)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return (rows[0] if rows else None), [r for r in rows[1:] if r and int(float(r[0])) <= iteration]


def _iteration_time(row: dict) -> float:
    return float(row.get("time/collection", 0.0)) + float(row.get("time/update", 0.0))


def _after_last_event_file(tb_dir):
    """Wait, if need be, until the clock's second is past every event file's in tb_dir.
    TensorBoard reads a directory's event files in name order, and a name is the creation second
    then a per-process counter compared as text ("...10" before "...9"): a resume's file made in
    the same second as the run's could be read first, and its purge step would not drop the old
    events (only a resume within a second of the run's start does this, as in the tests)."""
    parts = [f.name.split(".") for f in Path(tb_dir).glob("events.out.tfevents.*")]
    stamps = [int(p[3]) for p in parts if len(p) > 3 and p[3].isdigit()]
    if stamps and time.time() < max(stamps) + 1:
        time.sleep(max(stamps) + 1 - time.time())


class Logger:
    def __init__(self, out: Path, resume: bool, start_iteration: int = 0):
        self.out = out
        self.csv_path = out / "progress.csv"
        self.fields = None
        # cumulative iteration time (collection + update), the clock of "within N minutes of
        # training": evaluations and checkpoint writes are not in it
        self.train_time_s = 0.0
        self.tb = None
        tb_dir = out / "tb"
        if not resume and tb_dir.is_dir():   # a fresh run into an old directory: fresh events too
            for f in tb_dir.glob("events.out.tfevents.*"):
                f.unlink()
        self.tb_error = None
        try:
            from torch.utils.tensorboard import SummaryWriter
            # a resume re-runs the iterations after its checkpoint: purge_step drops their
            # old events, as _truncate drops their CSV rows
            self._catch_tb_thread_errors()   # before its thread starts
            if resume:
                _after_last_event_file(tb_dir)
            self.tb = SummaryWriter(str(tb_dir), purge_step=start_iteration + 1 if resume else None)
        except Exception:  # noqa: BLE001 - TensorBoard is optional at run time
            self.tb = None
        if self.csv_path.exists():
            if resume:
                self._truncate(start_iteration)
            else:   # a fresh run into an old directory starts a fresh log
                self.csv_path.unlink()

    def _catch_tb_thread_errors(self):
        """TensorBoard writes its events from a thread of its own, which on a failed write (a
        full disk) prints a traceback and dies; its error is kept instead and raised by the next
        `log` as a one-line WriteError naming the events folder."""
        import threading
        previous = self._previous_excepthook = threading.excepthook

        def hook(args):
            frames = []
            tb = args.exc_traceback
            while tb is not None:
                frames.append(tb.tb_frame.f_code.co_filename)
                tb = tb.tb_next
            if self.tb_error is None and any("tensorboard" in f for f in frames):
                self.tb_error = args.exc_value
                return
            previous(args)
        threading.excepthook = self._excepthook = hook

    def _truncate(self, start_iteration):
        """Drop rows logged after the checkpoint a resume starts from (they are re-run), so
        the CSV has each iteration once."""
        self.fields, keep = _rows_up_to(self.csv_path, start_iteration)
        if self.fields is None:
            return
        for r in keep:   # the clock restarts from the iterations kept (their own times, in order)
            self.train_time_s += _iteration_time(dict(zip(self.fields, r)))
        write_csv(self.csv_path, [self.fields, *keep])

    def log(self, it: int, stats: dict):
        if self.tb_error is not None:
            raise write_error(self.out / "tb", self.tb_error)
        self.train_time_s += _iteration_time(stats)
        stats = {**stats, "time/train_total_s": self.train_time_s}
        row = {"iteration": it, **{k: (float(v) if not isinstance(v, str) else v) for k, v in stats.items()}}
        new = self.fields is None
        if new:
            self.fields = list(row)
        elif added := [k for k in row if k not in self.fields]:
            # a statistic first reported after row 1 (or new since the run resumed from): a
            # column of its own, blank in the rows before, instead of being dropped
            self.fields += added
            with open(self.csv_path, newline="") as f:
                old = list(csv.reader(f))[1:]
            write_csv(self.csv_path, [self.fields, *[r + [""] * (len(self.fields) - len(r)) for r in old]])
        try:
            with open(self.csv_path, "a", newline="") as f:   # every key of the row is a column now
                w = csv.DictWriter(f, fieldnames=self.fields)
                if new:
                    w.writeheader()
                w.writerow(row)
        except OSError as e:
            raise write_error(self.csv_path, e) from None
        if self.tb is not None:
            for k, v in row.items():
                if k != "iteration" and isinstance(v, float):
                    self.tb.add_scalar(k, v, it)

    def close(self):
        if self.tb is not None:
            try:
                self.tb.close()
            except Exception:  # noqa: BLE001 - a failed events flush is not the error to report
                pass
        import threading
        if getattr(self, "_excepthook", None) is not None and threading.excepthook is self._excepthook:
            threading.excepthook = self._previous_excepthook   # the writer's thread is done


class PeriodicEval:
    """The evaluation protocol (`evaluate.evaluate`: no assist, all four poses, the deployable
    policy, deterministic) run on the learner's current policy when called (`train` calls it
    every `eval_every` iterations), one row per backend evaluated in `eval.csv` (iteration, env
    steps, training minutes, success, per pose, the terrain and backend evaluated on, and the
    motion metrics E_feet, E_smth, E_engy over the successful episodes, as `ftsr-bench eval`).
    Training statistics do not show it: the assisted population can look steady while the
    unassisted deterministic policy collapses. Why another backend: the two can disagree from
    one checkpoint to the next (a MuJoCo-trained run read 94.5 % on the MuJoCo protocol at
    iteration 2,200 and 3 % in PyBullet, where it had read 94.5 % at 2,100; docs/results.md, "The
    60-minute bar")."""

    FIELDS = ("iteration", "total_steps", "train_minutes", "success_rate", *POSES, "terrain", "backend",
              "e_feet", "e_smth", "e_engy")

    def __init__(self, out: Path, method, task_cfg: TaskConfig, episodes: int, seed: int,
                 terrain: str, resume: bool, start_iteration: int, eval_backends: tuple[str, ...] | None = None):
        self.path, self.method, self.task_cfg = out / "eval.csv", method, task_cfg
        self.episodes, self.seed, self.terrain = episodes, seed, terrain
        self.backends = tuple(eval_backends) if eval_backends else (task_cfg.backend,)
        self.rows = []   # as written, without the header
        if resume and self.path.exists():   # keep the rows up to the checkpoint resumed from
            header, kept = _rows_up_to(self.path, start_iteration)
            self.rows = [self._widen(dict(zip(header, r))) for r in kept]
        write_csv(self.path, [self.FIELDS, *self.rows])

    def _widen(self, old: dict) -> list:
        """A row written by an older version in this layout: rows before the terrain column were
        all on flat ground, rows before the backend column on the training backend; motion
        metrics they did not record stay empty."""
        fill = {"terrain": "flat", "backend": self.task_cfg.backend}
        return [old.get(k, fill.get(k, "")) for k in self.FIELDS]

    def __call__(self, learner, train_time_s: float) -> list[dict]:
        """Evaluates on each backend; returns the rows written, in `backends` order."""
        from .evaluate import evaluate
        policy = learner.policy
        if next(policy.parameters()).device.type != "cpu":   # the evaluation's tensors are numpy/CPU
            import copy
            policy = copy.deepcopy(policy).cpu()
        out = []
        for backend in self.backends:
            res = evaluate(policy, self.task_cfg, backend, self.terrain, self.episodes, self.seed,
                           num_envs=self.episodes, as_teacher=self.method.eval_as_teacher)
            row = {"iteration": learner.iteration, "total_steps": learner.total_steps,
                   "train_minutes": round(train_time_s / 60, 2), "success_rate": round(res["success_rate"], 4),
                   **{p: round(res["per_pose_success"][p], 4) if p in res["per_pose_success"] else ""
                      for p in POSES}, "terrain": self.terrain,
                   "backend": backend,
                   # over the successful episodes (metrics.summarize): empty where none succeeded
                   **{k: "" if res[k] is None else round(float(res[k]), 4) for k in ("e_feet", "e_smth", "e_engy")}}
            self.rows.append([row[k] for k in self.FIELDS])
            out.append(row)
        write_csv(self.path, [self.FIELDS, *self.rows])
        return out


def valid_eval_backends(names) -> bool:
    """Whether `names` (the periodic evaluation's backends) are one or more distinct backends;
    the one rule behind `train`'s ValueError and the CLI's --eval-backends error."""
    return bool(names) and all(n in backends.BACKENDS for n in names) and len(set(names)) == len(names)


# above this initial learning rate a warm start's first update is warned about (measured: 1e-3
# gives a first-update KL of 2.45 from the walking checkpoint at std 0.3, 1e-4 gives 0.017)
WARM_START_LR_WARN = 3e-4


def config_changes(given, saved) -> list[str]:
    """'field given X, saved Y' for every field (nested ones dotted) where two configs differ."""
    def flat(d, prefix=""):
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out
    a, b = flat(asdict(given)), flat(asdict(saved))
    return [f"{k} given {a.get(k)!r}, saved {b.get(k)!r}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def train(method, task_cfg, ppo_cfg, iterations: int, out: Path, seed: int = 0, resume: bool = False,
          init_from: str | None = None, checkpoint_every: int = 50, keep_every: int = 100,
          progress: bool = True, log=print, reset_std: float | tuple[float, ...] | None = None, eval_every: int = 0,
          eval_episodes: int = 100, eval_seed: int = 1234, eval_terrain: str = "flat",
          eval_backends: tuple[str, ...] | None = None, cli_args: dict | None = None, stages=()):
    """reset_std (with init_from): start the policy's exploration std at this value instead of
    the source's (the std is a trained parameter; a lower one makes training rollouts closer to
    the deterministic policy that is evaluated); one value for every joint or one per joint, in
    the action order. eval_every > 0: the evaluation protocol on the
    current policy every that many iterations (`PeriodicEval`, `eval.csv`; its time is not
    counted as training time), on each of `eval_backends` (default: the training backend), e.g.
    ("mujoco", "pybullet") for the sim-to-sim figure over training. cli_args: the parsed flags
    of `ftsr-bench train`, kept in config.json's run record (`run_record`). stages: the run's
    further stages (`recipe.Stage`): at each one's from_iteration the task and learner are built
    anew with its settings and go on from the weights reached (checkpoints record how many stages
    a run has entered, so a resume continues in the stage it was in)."""
    if eval_every < 0 or eval_episodes < 1:
        raise ValueError(f"eval_every {eval_every} / eval_episodes {eval_episodes}; valid: eval_every >= 0 "
                         "(0 = off), eval_episodes >= 1")
    if eval_backends is not None and not valid_eval_backends(eval_backends):
        raise ValueError(f"eval_backends {eval_backends!r}; valid: distinct names among "
                         f"{', '.join(backends.BACKENDS)}")
    if eval_every and eval_backends:   # refused now, not at the first evaluation after the work
        wrong = [b for b in eval_backends if b not in robots.TASK_BACKENDS[task_cfg.robot]]
        if wrong:
            raise ValueError(f"eval_backends {','.join(eval_backends)}: backend {wrong[0]!r} is not valid for robot "
                             f"{task_cfg.robot!r}; valid choices: {', '.join(robots.TASK_BACKENDS[task_cfg.robot])}")
    out = Path(out)
    last = out / "checkpoint_last.pt"
    resuming = resume and last.exists()   # resume-or-start: with no checkpoint yet, a fresh run
    if resuming:   # the warm start and its std made the run's start; a resume continues the saved run
        init_from = reset_std = None
    if reset_std is not None and not init_from:
        raise ValueError(f"reset_std {reset_std} needs init_from (a checkpoint to continue); valid: "
                         "--reset-std S together with --init-from CKPT")
    warm_start = None   # (dict, TaskConfig, PPOConfig) of init_from, read once
    if init_from:
        init_from = str(checkpoint.locate(init_from))
    if init_from and not resuming:
        warm_start = checkpoint.load(init_from)
        # the warm start takes every tensor whose shape matches: another robot's would fill some
        # hidden layers and nothing else, silently
        src_robot = warm_start[1].robot
        if src_robot != task_cfg.robot:
            raise ValueError(f"init_from {init_from!r} is a {src_robot!r} checkpoint, not one of robot "
                             f"{task_cfg.robot!r}; valid: a checkpoint trained on {task_cfg.robot!r}")
        n_joints = robots.get(task_cfg.robot).num_joints
        if reset_std is not None and not isinstance(reset_std, (int, float)) and len(reset_std) != n_joints:
            raise ValueError(f"reset_std {','.join(map(str, reset_std))} has {len(reset_std)} values; valid: one, "
                             f"or {n_joints} (one per joint of {task_cfg.robot!r}, in the action order)")
    check_device(ppo_cfg.device)
    # one writer per folder; what a killed writer left half-written goes first
    with folder_lock(out, holder_command()):
        remove_stale_temporaries(out)
        if resume and not resuming:   # said, so a mistyped --out does not pass unnoticed
            log(f"resume: no {last} yet, starting a fresh run")
        from .recipe import stage_configs
        entered = 0   # stages the run is in (a resume's checkpoint says)
        if resuming:
            d, saved_task, saved_ppo = checkpoint.load(last)
            entered = int(d.get("extra", {}).get("stages_entered", 0))
            if entered > len(stages):
                raise ValueError(f"{last} is in stage {entered} of its run; the recipe given has {len(stages)} "
                                 f"stage(s); valid: the run's recipe (--config {out / 'config.json'})")
            task_cfg, ppo_cfg = stage_configs(task_cfg, ppo_cfg, stages[:entered])
            if d["method"] != method.name:   # another learner's state does not load (torch's error said only that)
                raise ValueError(f"{last} is a {d['method']!r} run; method {method.name!r} cannot resume it; valid: "
                                 f"--method {d['method']}, or another --out for a new run")
            # an exact resume continues the run as saved: say which of this call's settings it ignores
            changed = config_changes(task_cfg, saved_task) + config_changes(ppo_cfg, saved_ppo)
            if changed:
                log(f"resume: the run's saved configuration is kept; {len(changed)} setting(s) given here differ: "
                    + "; ".join(changed[:4]) + ("; ..." if len(changed) > 4 else ""))
            task_cfg, ppo_cfg = saved_task, saved_ppo
        env, learner = build(method, task_cfg, ppo_cfg, seed)
        if ppo_cfg.update_precision == "bfloat16" and cpu_bf16_matmul() is False:
            log("warning: update_precision bfloat16 on a CPU without " + " / ".join(BF16_CPU_FLAGS)
                + ": the update runs ~4x slower than float32 here (docs/results.md, \"Learner timing\")")
        if resuming:
            restore(env, learner, d)
            log(f"resumed from {last} at iteration {learner.iteration}")
        elif init_from:
            d0 = warm_start[0]
            # a weights-only (shipped) checkpoint keeps its learner config at the top level only;
            # the latent transplant of a proprioception-only learner reads it from the state
            learner.load_state_dict({"ppo_config": d0["ppo_config"], **d0["state"]}, weights_only_policy=True)
            if reset_std is not None:
                with torch.no_grad():
                    learner.policy.log_std.copy_(torch.log(torch.as_tensor(reset_std, dtype=learner.policy.log_std.dtype)
                                                           .expand_as(learner.policy.log_std)))
            log(f"initialized weights from {init_from}" + ("" if reset_std is None else f", policy std {reset_std}"))
            if learner.warm_start_missing:   # e.g. the cost critics of a walk_pretrain source
                log(f"warm start: {len(learner.warm_start_missing)} tensors not in {init_from} keep their fresh "
                    f"initialization ({', '.join(learner.warm_start_missing[:6])}"
                    + (", ..." if len(learner.warm_start_missing) > 6 else "") + ")")
            if ppo_cfg.learning_rate > WARM_START_LR_WARN:
                log(f"warning: initial learning rate {ppo_cfg.learning_rate:g} on a warm start: a fresh Adam's first "
                    f"steps moved such a policy by a KL of ~2.5 in the first update (walking start, std 0.3; ~280 "
                    f"for a trained policy at std 0.08); ppo.learning_rate=1e-4 kept it at ~0.02 (docs/deviations.md)")
        # what the configs do not hold (the warm start, its std, the budget, the evaluation) goes in
        # the run record, so that the folder alone says how its run was made
        record = run_record(iterations, seed, None if resuming else init_from, None if resuming else reset_std,
                            checkpoint_every, keep_every, eval_every, eval_episodes, eval_seed,
                            eval_terrain, eval_backends, cli_args, stages)
        config = {"method": method.name, "task": checkpoint._plain(task_cfg), "ppo": checkpoint._plain(ppo_cfg),
                  "run": record, "resumes": []}
        if resuming:   # the first start's record stays; each resume adds its own
            try:
                before = json.loads((out / "config.json").read_text())
            except (OSError, ValueError):
                before = {}
            config["run"] = before.get("run")   # None: a run from before run records existed
            config["resumes"] = [*before.get("resumes", []), {"from_iteration": learner.iteration, **record}]
            if "fork" in before:   # scripts/fork_run.py: the run this one branched from, and what changed
                config["fork"] = before["fork"]
        logger = Logger(out, resume, learner.iteration)

        def periodic_eval(task_cfg, resume):   # the evaluation of the stage the run is in
            run_now = {"run.eval_terrain": eval_terrain, "run.eval_backends": eval_backends}
            for st in stages[:entered]:
                run_now.update(st.run_settings())
            return (PeriodicEval(out, method, task_cfg, eval_episodes, eval_seed, run_now["run.eval_terrain"],
                                 resume, learner.iteration, run_now["run.eval_backends"]) if eval_every else None)
        evaluator = periodic_eval(task_cfg, resume)
        write_json(out / "config.json", config)   # after the logs were read: a resume that fails there adds nothing
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=iterations, initial=learner.iteration, unit="it", file=sys.stderr,
                       dynamic_ncols=True, mininterval=2.0)
        start = time.time()
        try:
            while learner.iteration < iterations:
                if entered < len(stages) and learner.iteration >= stages[entered].from_iteration:
                    stage = stages[entered]
                    task_cfg, ppo_cfg = stage_configs(task_cfg, ppo_cfg, [stage])
                    env, learner = next_stage(method, env, learner, task_cfg, ppo_cfg, seed)
                    entered += 1
                    evaluator = periodic_eval(task_cfg, True)
                    log(f"stage {entered} from iteration {learner.iteration}: "
                        + ", ".join(f"{k}={v!r}" for k, v in stage.settings.items()))
                    continue
                stats = learner.iterate()
                it = learner.iteration
                logger.log(it, stats)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(f"{stats['steps_per_s']:.0f} st/s h={stats.get('height/mean', 0):.2f} "
                                        f"stage={stats.get('stage', 0)} succ={stats.get('success_proxy', 0):.2f} "
                                        f"F={stats.get('force/mean_N', 0):.0f}N")
                if it % checkpoint_every == 0 or it == iterations:
                    # the kept file first: a kill between the two leaves `last` before this
                    # iteration, so the resume re-runs it and writes the kept file again
                    if it % keep_every == 0 or it == iterations:
                        save_checkpoint(learner, method, task_cfg, ppo_cfg, out / f"checkpoint_{it:05d}.pt", entered)
                    save_checkpoint(learner, method, task_cfg, ppo_cfg, last, entered)
                if evaluator is not None and (it % eval_every == 0 or it == iterations):
                    for row in evaluator(learner, logger.train_time_s):
                        log(f"eval it {it} ({row['train_minutes']:.1f} min of training, {row['total_steps']} env steps, "
                            f"{row['backend']}): {row['success_rate']:.1f} % (front {row['front']}, back {row['back']}, "
                            f"left {row['left']}, right {row['right']}; E_smth {row['e_smth'] if row['e_smth'] != '' else '-'})")
        finally:
            if bar is not None:
                bar.close()
            logger.close()
        log(f"trained {method.name} for {learner.iteration} iterations "
            f"({learner.total_steps} env steps) in {time.time() - start:.0f} s -> {out}")
        log(f"  checkpoints {out / 'checkpoint_last.pt'} (kept: {out / 'checkpoint_NNNNN.pt'}); logs "
            f"{out / 'progress.csv'}" + (f", {out / 'eval.csv'}" if eval_every else "")
            + f"; TensorBoard {out / 'tb'}; settings {out / 'config.json'} (a recipe: --config)")
        log(f"  evaluate: ftsr-bench eval --checkpoint {out / 'checkpoint_last.pt'} --episodes 200 --seed 777")
        return learner


def next_stage(method, env, learner, task_cfg, ppo_cfg, seed):
    """(env, learner) of a run's next stage: built anew from its configs and warm-started from
    `learner`'s weights (a fresh optimizer at ppo.learning_rate, a fresh task), with the iteration
    count and env steps going on."""
    state = {"ppo_config": checkpoint._plain(learner.cfg), **learner.state_dict()}
    env.close()
    env, new = build(method, task_cfg, ppo_cfg, seed)
    new.load_state_dict(state, weights_only_policy=True)
    new.iteration, new.total_steps = learner.iteration, learner.total_steps
    return env, new


def run_record(iterations, seed, init_from, reset_std, checkpoint_every, keep_every, eval_every, eval_episodes,
               eval_seed, eval_terrain, eval_backends, cli_args=None, stages=()) -> dict:
    """config.json's "run" (and each "resumes" entry): the train() arguments that are not in the
    task and learner configs, the warm start's file SHA-256, the start time (UTC), the package
    version and, from the CLI, every parsed flag."""
    from . import __version__

    def plain(v):   # JSON-ready: tuples as lists, paths and other objects as text
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v if v is None or isinstance(v, (bool, int, float, str)) else str(v)
    return {"iterations": iterations, "seed": seed,
            "init_from": None if init_from is None else str(init_from),
            "init_from_sha256": None if init_from is None else hashlib.sha256(Path(init_from).read_bytes()).hexdigest(),
            "reset_std": plain(reset_std), "checkpoint_every": checkpoint_every, "keep_every": keep_every,
            "eval_every": eval_every, "eval_episodes": eval_episodes, "eval_seed": eval_seed,
            "eval_terrain": eval_terrain, "eval_backends": plain(eval_backends),
            "stages": [{"from_iteration": st.from_iteration, "settings": {k: plain(v) for k, v in st.settings.items()}}
                       for st in stages],
            "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "ftsr_bench_version": __version__,
            "cli": None if cli_args is None else {k: plain(v) for k, v in cli_args.items()}}


def save_checkpoint(learner, method, task_cfg, ppo_cfg, path, stages_entered: int = 0):
    extra = {"stages_entered": stages_entered} if stages_entered else {}
    if hasattr(learner.task, "full_state"):
        extra["env_state"] = learner.task.full_state()
    checkpoint.save(path, method.name, task_cfg, ppo_cfg, learner.state_dict(), extra=extra)


def export_weights(src, dst):
    d, task_cfg, ppo_cfg = checkpoint.load(src)
    checkpoint.save(dst, d["method"], task_cfg, ppo_cfg, d["state"], weights_only=True)


__all__ = ["train", "run_record", "configs_for", "build", "save_checkpoint", "export_weights", "PeriodicEval"]
