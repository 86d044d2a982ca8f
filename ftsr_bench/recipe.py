"""Recipes: a run's whole configuration under dotted names, in a TOML file or a run's config.json.

A recipe has a `method` (a preset of `baselines.METHODS`) and four sections, each a typed, frozen
dataclass that validates itself:

    [run]            RunConfig: iterations, seed, warm start, checkpoints, evaluation
    [task]           TaskConfig (`ftsr_bench.config`), with [task.force] ForceGuidanceConfig,
                     [task.curriculum] ForceCurriculumConfig and [task.dr] DomainRandomization
    [ppo]            PPOConfig (`ftsr_bench.learn.config`)

Every setting is named by its section path and field, e.g. `task.force.adapt_low`,
`ppo.entropy_coef`, `run.iterations`; `ftsr-bench config keys` lists them all with their types and
defaults. Resolution, later wins:

    1. the method preset at the run's robot, size and length (`train.configs_for`: F_max from the
       robot's mass, t_tag at 3/8 of the iterations, the preset's task and learner overlays);
    2. the recipe file (`--config F`: TOML, or any run's config.json, which holds every setting);
    3. `--set KEY=VALUE` (VALUE in TOML syntax: 0.3, true, [0.4, 0.7, 0.75], "adaptive" or a bare
       word; `none` for None);
    4. the everyday flags given on the command line (--method, --seed, --iterations, --num-envs,
       --robot, --backend, --terrain, --init-from, --eval-every, --device).

`task.seed` is always `run.seed` (one seed per run). A config.json's record-only keys (start time,
version, the warm start's SHA-256, the CLI's flags, resumes, fork) are read and ignored.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import numbers
import tomllib
import types
import typing
from dataclasses import dataclass
from pathlib import Path

from .config import DomainRandomization, TaskConfig
from .force import ForceCurriculumConfig, ForceGuidanceConfig
from .learn.config import PPOConfig


# the run settings a stage may change (the others are the run's as a whole)
STAGE_RUN_KEYS = ("run.eval_terrain", "run.eval_backends")


@dataclass(frozen=True)
class Stage:
    """One more stage of the same run: from iteration `from_iteration` on, the run goes on with
    `settings` ({dotted key: value} of task.* and ppo.* settings, and run.eval_terrain /
    run.eval_backends) laid over the configuration of the stage before, from the weights reached
    there. Like a warm start, the stage's learner gets a fresh optimizer at its
    `ppo.learning_rate` and its task a fresh help schedule and curricula; the iteration count, the
    env steps and the training clock go on. E.g. the terrain of the paper's table once the help
    is off on flat ground:

        [[run.stages]]
        from_iteration = 2100
        settings = {"task.terrain" = "slope+steps", "task.force.adapt_start" = 0.0}
    """
    from_iteration: int
    settings: dict

    def __post_init__(self):
        if not (isinstance(self.from_iteration, numbers.Integral) and not isinstance(self.from_iteration, bool)
                and self.from_iteration >= 1):
            raise ValueError(f"run.stages: from_iteration = {self.from_iteration!r} is not valid; valid: an integer >= 1")
        if not isinstance(self.settings, dict) or not self.settings:
            raise ValueError(f"run.stages: settings = {self.settings!r} is not valid; valid: a table of one or more "
                             "dotted settings, e.g. {\"task.terrain\" = \"slope\"}")
        settings = _checked(flatten(self.settings), schema())
        bad = next((k for k in settings if k.startswith("run.") and k not in STAGE_RUN_KEYS), None)
        if bad is not None:
            raise RecipeError(f"run.stages: setting {bad} is the whole run's; valid in a stage: task.* and ppo.* "
                              f"keys, {', '.join(STAGE_RUN_KEYS)}")
        object.__setattr__(self, "from_iteration", int(self.from_iteration))
        object.__setattr__(self, "settings", settings)

    def learner_settings(self) -> dict:
        return {k: v for k, v in self.settings.items() if not k.startswith("run.")}

    def run_settings(self) -> dict:
        return {k: v for k, v in self.settings.items() if k.startswith("run.")}


def stage_configs(task, ppo, stages) -> tuple:
    """(task, ppo) of a run after `stages` (each laid over the one before)."""
    for st in stages:
        task, ppo = with_settings(task, ppo, st.learner_settings())
    return task, ppo


@dataclass(frozen=True)
class RunConfig:
    """What a run does with its task and learner: how long, from where, what it keeps and
    evaluates. The everyday flags of `ftsr-bench train` set some of these."""
    iterations: int = 800                 # PPO iterations in all, counting those of a resumed run
    seed: int = 0                         # the learner's and the task's seed
    init_from: str | None = None          # warm start: a checkpoint whose weights the run starts from
    reset_std: float | tuple[float, ...] | None = None   # with init_from: the policy std to start at (one, or one per joint)
    checkpoint_every: int = 25            # OUT/checkpoint_last.pt every N iterations (and at the end)
    keep_every: int = 50                  # OUT/checkpoint_NNNNN.pt kept every N iterations
    eval_every: int = 0                   # the evaluation protocol every N iterations into OUT/eval.csv (0 = off)
    eval_episodes: int = 100              # episodes of each of those evaluations
    eval_seed: int = 1234                 # their seed (the same episodes each time)
    eval_terrain: str = "flat"            # their terrain
    eval_backends: tuple[str, ...] | None = None   # their backends (None: the training backend)
    stages: tuple[Stage, ...] = ()        # more stages of the same run, in order (Stage)

    def __post_init__(self):
        from backends import BACKENDS

        from backends.terrain import terrain_types

        def check(ok, name, valid):
            if not ok:
                raise ValueError(f"run.{name} = {getattr(self, name)!r} is not valid; valid: {valid}")
        for name, lo in (("iterations", 1), ("checkpoint_every", 1), ("keep_every", 1), ("eval_every", 0),
                         ("eval_episodes", 1), ("seed", 0), ("eval_seed", 0)):
            v = getattr(self, name)
            check(isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= lo, name, f"an integer >= {lo}")
            object.__setattr__(self, name, int(v))
        std = self.reset_std
        stds = () if std is None else (std,) if isinstance(std, numbers.Real) else std
        check(all(isinstance(s, numbers.Real) and 0.05 <= s <= 2.0 for s in stds), "reset_std",
              "none, or one or per-joint values in 0.05..2.0")
        check(self.init_from is None or isinstance(self.init_from, str), "init_from", "none or a checkpoint path")
        try:
            terrain_types(self.eval_terrain)
        except (ValueError, TypeError):
            check(False, "eval_terrain", "a terrain name (see --terrain)")
        eb = self.eval_backends
        check(eb is None or (len(eb) > 0 and set(eb) <= set(BACKENDS) and len(set(eb)) == len(eb)),
              "eval_backends", f"none, or distinct names among {', '.join(BACKENDS)}")
        starts = [st.from_iteration for st in self.stages]
        check(all(isinstance(st, Stage) for st in self.stages) and starts == sorted(set(starts)), "stages",
              "stages in order of distinct from_iteration")


SECTIONS = {"run": RunConfig, "task": TaskConfig, "ppo": PPOConfig}
NESTED = {TaskConfig: {"force": ForceGuidanceConfig, "curriculum": ForceCurriculumConfig,
                       "dr": DomainRandomization}}
RECORD_ONLY = {"run.init_from_sha256", "run.started_utc", "run.ftsr_bench_version", "run.cli"}
TOP_RECORD_ONLY = {"resumes", "fork"}
# set from run.seed, not by themselves (one seed per run)
DERIVED = {"task.seed": "run.seed"}
# the everyday flags of `ftsr-bench train` and the settings they set
EVERYDAY = {"iterations": "run.iterations", "seed": "run.seed", "num_envs": "task.num_envs",
            "robot": "task.robot", "backend": "task.backend", "terrain": "task.terrain",
            "init_from": "run.init_from", "eval_every": "run.eval_every", "device": "ppo.device"}


# settings removed after they were measured not to help (docs/notebook/removed.md): a recipe or
# checkpoint that holds one at the value that meant "off" (ANY: any value, it only mattered when
# the mechanism was on) reads as before; another value is refused, since its run cannot be redone
ANY = object()
REMOVED = {"task.force.form": "wrench", "task.force.lift_max": ANY, "task.force.withdraw": "scale",
           "task.force.h_floor": ANY, "task.force.adapt_stall": 0, "task.force.adapt_stall_factor": ANY,
           "task.force.adapt_stall_ceiling": ANY, "task.rise_start_help_share": 1.0,
           "ppo.noise_correlation": 0.0, "task.assist_shown_share": 0.0, "task.assist_split_on_rise": None,
           "task.assist_pose_pressure": False, "task.assist_off_at": None}


def drop_removed(values: dict, prefix: str = "", where: str = "recipe") -> dict:
    """`values` (flat dotted keys, or one section's fields under `prefix`) without the removed
    settings; RecipeError naming the first that is set to anything but its "off" value."""
    out = {}
    for k, v in values.items():
        key = prefix + k
        if key in REMOVED:
            off = REMOVED[key]
            if off is not ANY and v != off:
                raise RecipeError(f"{where} sets {key} = {v!r}, a mechanism removed after it was measured not to "
                                  f"help (docs/notebook/removed.md); valid: {off!r} or leaving it out")
            continue
        out[k] = v
    return out


@dataclass(frozen=True)
class Recipe:
    method: str
    run: RunConfig
    task: TaskConfig
    ppo: PPOConfig


class RecipeError(ValueError):
    pass


# -- the schema ------------------------------------------------------------------------------
def _hints(cls):
    import ftsr_bench.config
    import ftsr_bench.force
    import ftsr_bench.learn.config
    ns = {**vars(ftsr_bench.config), **vars(ftsr_bench.force), **vars(ftsr_bench.learn.config), "Stage": Stage}
    return typing.get_type_hints(cls, globalns=ns)


def schema() -> dict:
    """{dotted key: (type hint, default)} of every setting."""
    out = {}

    def walk(prefix, cls):
        hints = _hints(cls)
        for f in dataclasses.fields(cls):
            sub = NESTED.get(cls, {}).get(f.name)
            if sub is not None:
                walk(f"{prefix}{f.name}.", sub)
                continue
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            out[prefix + f.name] = (hints[f.name], default)
    for name, cls in SECTIONS.items():
        walk(f"{name}.", cls)
    return out


def describe_type(hint) -> str:
    """A type hint in words, for error messages and `config keys`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe_type(a) for a in args)
    if hint is type(None):
        return "none"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {describe_type(args[0])}"
        return f"a list of {len(args)} ({', '.join(describe_type(a) for a in args)})"
    return {bool: "true/false", int: "an integer", float: "a number", str: "a string",
            Stage: "a table {from_iteration = N, settings = {KEY = VALUE, ...}}"}.get(hint, str(hint))


def coerce(value, hint, key):
    """`value` (from TOML, JSON or --set) as the type `hint` asks for; RecipeError if it cannot be."""
    def fail():
        raise RecipeError(f"setting {key} = {value!r} is not valid; valid: {describe_type(hint)}")
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None or (isinstance(value, str) and value.lower() == "none"):
            if type(None) in args:
                return None
        for a in [a for a in args if a is not type(None)]:
            try:
                return coerce(value, a, key)
            except RecipeError:
                continue
        fail()
    if hint is type(None):
        if value is None or (isinstance(value, str) and value.lower() == "none"):
            return None
        fail()
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            fail()
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], key) for v in value)
        if len(value) != len(args):
            fail()
        return tuple(coerce(v, a, key) for v, a in zip(value, args))
    if hint is Stage:
        if isinstance(value, Stage):
            return value
        if not isinstance(value, dict) or set(value) != {"from_iteration", "settings"}:
            raise RecipeError(f"setting {key}: {value!r} is not valid; valid: a table with from_iteration and "
                              "settings")
        try:
            return Stage(value["from_iteration"], value["settings"])
        except (ValueError, TypeError) as e:
            raise RecipeError(_dotted(str(e), "")) from None
    if hint is bool:
        if isinstance(value, bool):
            return value
        fail()
    if hint is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
        fail()
    if hint is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str) and value.lower() in ("inf", "+inf", "-inf", "nan"):
            return float(value)
        fail()
    if hint is str:
        if isinstance(value, str):
            return value
        fail()
    return value


def closest(key: str, keys) -> str:
    near = difflib.get_close_matches(key, keys, n=3, cutoff=0.5)
    if not near:   # a field name without its section, or in the wrong one: match the field alone
        leaves = difflib.get_close_matches(key.rsplit(".", 1)[-1], {k.rsplit(".", 1)[-1] for k in keys},
                                           n=3, cutoff=0.5)
        near = [k for k in keys if k.rsplit(".", 1)[-1] in leaves][:3]
    return ", ".join(near) if near else "see `ftsr-bench config keys`"


def check_key(key: str, keys) -> None:
    if key in DERIVED:
        raise RecipeError(f"setting {key} is set by {DERIVED[key]}; valid: --set {DERIVED[key]}=VALUE")
    if key not in keys:
        raise RecipeError(f"unknown setting {key!r}; closest: {closest(key, keys)}")


# -- reading ---------------------------------------------------------------------------------
def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def read_file(path) -> dict:
    """{"method": ..., dotted key: value} of a recipe file (TOML, or a run's config.json)."""
    path = Path(path)
    if not path.is_file():
        raise RecipeError(f"recipe {str(path)!r} does not exist" + ("; valid: a file (a run folder holds "
                          "config.json)" if path.is_dir() else "; valid: a .toml recipe or a run's config.json"))
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as e:
        raise RecipeError(f"recipe {str(path)!r} is not valid {'JSON' if path.suffix == '.json' else 'TOML'}: "
                          f"{str(e).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise RecipeError(f"recipe {str(path)!r} is not a table of settings")
    for k in TOP_RECORD_ONLY:
        data.pop(k, None)
    method = data.pop("method", None)
    # task.seed is run.seed (a config.json holds both)
    flat = {k: v for k, v in flatten(data).items()
            if k != "task.seed" and not any(k == r or k.startswith(r + ".") for r in RECORD_ONLY)}
    flat = drop_removed(flat, where=f"recipe {str(path)!r}")
    if path.suffix == ".json" and isinstance(data.get("run"), dict):   # a run record: its run had the stages it lists
        flat.setdefault("run.stages", [])
    if method is not None:
        flat["method"] = method
    return flat


def parse_set(text: str) -> tuple[str, object]:
    """KEY=VALUE of --set: VALUE in TOML syntax, or a bare word as a string."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise RecipeError(f"--set {text!r} is not KEY=VALUE; valid: e.g. --set ppo.entropy_coef=0.002")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


# -- resolving -------------------------------------------------------------------------------
def resolve(config: str | Path | None = None, sets=(), **everyday) -> Recipe:
    """The recipe of `config` (a file, or None for the method's defaults), then `sets` (KEY=VALUE
    strings or (key, value) pairs), then the `everyday` flags given (None = not given)."""
    import baselines

    from .train import configs_for
    keys = schema()
    given = read_file(config) if config is not None else {}
    for text in sets:
        k, v = parse_set(text) if isinstance(text, str) else text
        given[k] = v
    for name, value in everyday.items():
        if name == "method":
            if value is not None:
                given["method"] = value
            continue
        if name not in EVERYDAY:
            raise TypeError(f"resolve() got an unknown flag {name!r}")
        if value is not None:
            given[EVERYDAY[name]] = value
    method_name = given.pop("method", "ftsr")
    if method_name not in baselines.METHODS:
        raise RecipeError(f"unknown method {method_name!r}; valid choices: {', '.join(baselines.METHODS)}")
    m = baselines.get(method_name)
    # the preset's own run settings (its budget, warm start, stages) under those given
    given = {**{k: v for k, v in m.settings.items() if k.startswith("run.")}, **given}
    values = _checked(given, keys)
    if "ppo.network" in values and "ppo.shared_critic" not in values:   # as train.configs_for pairs them
        values["ppo.shared_critic"] = values["ppo.network"] == "cpu"
    run_kw = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("run.")}
    run = _build(RunConfig, run_kw, "run.")

    def arg(key, default):   # given, else the preset's, else the default
        return values.get(key, m.settings.get(key, default))
    task, ppo = configs_for(m, arg("task.robot", "wheeled_biped"), arg("task.backend", "mujoco"),
                            arg("task.terrain", "mixed"), arg("task.num_envs", 512), run.iterations, run.seed,
                            {k: v for k, v in values.items() if k.startswith(("task.", "ppo."))})
    task = dataclasses.replace(task, seed=run.seed)
    stage_configs(task, ppo, run.stages)   # every stage's settings are valid where they apply
    return Recipe(method_name, run, task, ppo)


def _checked(given: dict, keys: dict) -> dict:
    """`given` {dotted key: value} with every key checked and every value coerced to its type."""
    for k in given:
        check_key(k, keys)
    return {k: coerce(v, keys[k][0], k) for k, v in given.items()}


def _apply(task: TaskConfig, ppo: PPOConfig, values: dict):
    """(task, ppo) with the task.* and ppo.* entries of checked `values` laid over them."""
    return (_overlay(task, {k: v for k, v in values.items() if k.startswith("task.")}, "task."),
            _overlay(ppo, {k: v for k, v in values.items() if k.startswith("ppo.")}, "ppo."))


def _build(cls, kw, prefix):
    try:
        return cls(**kw)
    except (ValueError, TypeError) as e:
        raise RecipeError(_dotted(str(e), prefix)) from None


def _dotted(message: str, prefix: str) -> str:
    """A dataclass's own error ("PPOConfig.x = ... is not valid") with the setting's dotted name."""
    for cls_name, p in (("PPOConfig.", "ppo."), ("TaskConfig.", "task."), ("ForceGuidanceConfig.", "task.force."),
                        ("ForceCurriculumConfig.", "task.curriculum."), ("DomainRandomization.", "task.dr.")):
        message = message.replace(cls_name, p)
    return message.splitlines()[0]


def _overlay(obj, values: dict, prefix: str):
    """`obj` with the dotted `values` under `prefix` replaced (nested dataclasses rebuilt)."""
    direct, nested = {}, {}
    for k, v in values.items():
        rest = k[len(prefix):]
        if "." in rest:
            head = rest.split(".", 1)[0]
            nested.setdefault(head, {})[k] = v
        else:
            direct[rest] = v
    for head, sub in nested.items():
        direct[head] = _overlay(getattr(obj, head), sub, f"{prefix}{head}.")
    try:
        return dataclasses.replace(obj, **direct)
    except (ValueError, TypeError) as e:
        message = _dotted(str(e), prefix)
        first = message.split(" ", 1)[0]
        if first in {f.name for f in dataclasses.fields(obj)}:   # a bare field name: its dotted key
            message = prefix + message
        raise RecipeError(message) from None


def with_settings(task: TaskConfig, ppo: PPOConfig, settings: dict):
    """(task, ppo) with `settings` ({dotted key: value} of task.* and ppo.* keys) applied and
    validated, as --set would."""
    bad = next((k for k in settings if not k.startswith(("task.", "ppo."))), None)
    if bad is not None:
        check_key(bad, schema())   # an unknown key is named as such first
        raise RecipeError(f"setting {bad} is not a task or learner setting; valid: a task.* or ppo.* key")
    return _apply(task, ppo, _checked(settings, schema()))


# -- writing ---------------------------------------------------------------------------------
def as_dict(recipe: Recipe) -> dict:
    """{"method": ..., "run": {...}, "task": {...}, "ppo": {...}} of plain values."""
    from .checkpoint import _plain
    return {"method": recipe.method, "run": _plain(recipe.run), "task": _plain(recipe.task),
            "ppo": _plain(recipe.ppo)}


def _toml_value(v) -> str:
    if v is None:
        return '"none"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):   # an inline table (a stage); its dotted keys quoted
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")


def to_toml(recipe: Recipe, header: str = "") -> str:
    """The recipe as TOML that `resolve(config=...)` reads back to the same recipe. Settings that
    are None are written as "none"; `task.seed` is left out (it is `run.seed`)."""
    d = as_dict(recipe)
    lines = [f"# {line}" if line else "#" for line in header.splitlines()] + ([""] if header else [])
    lines.append(f"method = {_toml_value(d['method'])}")

    def table(name, values):
        plain = {k: v for k, v in values.items() if not isinstance(v, dict)}
        if name == "task":
            plain.pop("seed", None)
        lines.extend(["", f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in plain.items()])
        for k, v in values.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)
    for section in SECTIONS:
        table(section, d[section])
    return "\n".join(lines) + "\n"


# -- the former options of `ftsr-bench train` ---------------------------------------------------
# flag -> the setting(s) it became (docs/config.md is written from this table)
FORMER_OPTIONS = {
    "--t-tag": "task.force.t_tag", "--f-max-mg": "task.force.f_max (in N: 1.47 m g is 399.5 N on the wheeled biped)",
    "--force-schedule": "task.force.schedule", "--force-scale-start": "task.force.adapt_start",
    "--adapt-band": "task.force.adapt_low and task.force.adapt_high", 
    "--adapt-giveback": "task.force.adapt_giveback",
    "--adapt-statistic": "task.force.adapt_statistic",
    "--pose-curriculum": "task.pose_curriculum=true", "--assist-dropout": "task.assist_dropout",
    "--assist-spread": "task.assist_spread", "--assist-per-pose": "task.assist_per_pose=true",
    "--assist-split-below": "task.assist_split_below", "--assist-motor-speed": "task.assist_motor_speed",
    "--assist-observed": "task.assist_observed", "--rise-starts": "task.rise_starts",
    "--rise-start-capacity": "task.rise_start_capacity", "--rise-start-draw": "task.rise_start_draw",
    "--rise-start-mirror": "task.rise_start_mirror=true",
    "--episode-success": "task.episode_success", "--stage-heights": "task.stage_heights=[H1, H2, H3]",
    "--reward-weight": 'task.reward_weights=[["TERM", W0, W1, W2], ...] ("none" for off)',
    "--reward-poses": 'task.reward_poses=[["TERM", ["POSE", ...]], ...]', "--initial-stage": "task.initial_stage",
    "--episode-s": "task.episode_s", "--friction-combine": "task.friction_combine",
    "--restitution-combine": "task.restitution_combine",
    "--network": "ppo.network (ppo.shared_critic follows it unless set: true for cpu)",
    "--update-precision": "ppo.update_precision", "--compile-update": "ppo.compile_update=true",
    "--entropy-coef": "ppo.entropy_coef", "--learning-rate": "ppo.learning_rate", "--desired-kl": "ppo.desired_kl",
    "--desired-kl-unassisted": "ppo.desired_kl_unassisted", "--max-std": "ppo.max_std",
    "--num-steps": "ppo.num_steps", "--ppo-epochs": "ppo.epochs", "--student-epochs": "ppo.student_epochs",
    "--critic-warmup": "ppo.critic_warmup", "--symmetry": "ppo.symmetry", "--symmetry-coef": "ppo.symmetry_coef",
    "--self-imitation": "ppo.imitation_coef", "--self-imitation-max-scale": "ppo.imitation_max_scale",
    "--self-imitation-per-pose": "ppo.imitation_per_pose=true",
    "--self-imitation-pose-draw": "ppo.imitation_pose_draw", "--reset-std": "run.reset_std",
    "--checkpoint-every": "run.checkpoint_every", "--keep-every": "run.keep_every",
    "--eval-episodes": "run.eval_episodes", "--eval-seed": "run.eval_seed", "--eval-terrain": "run.eval_terrain",
    "--eval-backends": 'run.eval_backends=["mujoco", "pybullet"]',
}


# former options of the mechanisms removed (REMOVED)
REMOVED_OPTIONS = {"--adapt-stall": "the stall step", "--adapt-stall-factor": "the stall step",
                   "--adapt-stall-ceiling": "the stall step", "--no-adapt-stall-ceiling": "the stall step",
                   "--force-withdraw": "withdrawal by height", "--assist-form": "the lift form of the help",
                   "--lift-max": "the lift form of the help",
                   "--rise-start-help-share": "banking only low-help rises"}


def former_option_message(flag: str) -> str | None:
    """The one-line pointer for a former `train` option, or None if `flag` was never one."""
    name = flag.split("=", 1)[0]
    if name in REMOVED_OPTIONS:
        return (f"option {name} was removed with {REMOVED_OPTIONS[name]}, measured not to help "
                "(docs/notebook/removed.md)")
    target = FORMER_OPTIONS.get(name)
    if target is None:
        return None
    key = target.split(" ", 1)[0]
    how = key if "=" in key else f"{key}=VALUE"
    return f"option {flag.split('=', 1)[0]} was replaced by a setting: --set {how} (docs/config.md maps every former option)"
