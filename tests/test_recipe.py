"""Recipes (ftsr_bench.recipe): one schema, recipe files, `--set`, `config show`, reproduction
from a run's config.json, the shipped recipes, and the evaluation protocol derived from the
schema's training-only marks."""
import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "ftsr_bench.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize("method", ["ftsr", "ftsr_paper", "host", "no_teacher_student", "force_curriculum", "walk_pretrain"])
def test_config_show_reads_back_to_the_same_recipe(method, tmp_path):
    from ftsr_bench.recipe import resolve, to_toml
    r = resolve(method=method, seed=5, iterations=300)
    path = tmp_path / "r.toml"
    path.write_text(to_toml(r))
    assert resolve(path) == r


def test_config_show_prints_the_default_recipe_as_toml(tmp_path):
    import tomllib

    from ftsr_bench.recipe import resolve
    r = cli("config", "show", "--method", "ftsr", "--out", tmp_path / "ftsr.toml")
    assert r.returncode == 0, r.stderr
    data = tomllib.loads(r.stdout)
    assert data["method"] == "ftsr" and data["run"]["iterations"] == 4000 and data["task"]["force"]["schedule"] == "adaptive"
    assert data["run"]["stages"][0]["settings"]["task.terrain"] == "slope+steps"
    assert (tmp_path / "ftsr.toml").read_text() == r.stdout
    assert resolve(tmp_path / "ftsr.toml") == resolve(method="ftsr")


def test_set_reaches_every_section_and_nested_table():
    from ftsr_bench.recipe import resolve
    r = resolve(None, ["ppo.entropy_coef=0.002", "ppo.learning_rate=1e-4", "task.force.schedule=adaptive",
                       "task.force.adapt_statistic=episode_success", "task.force.adapt_low=0.5",
                       "task.force.adapt_high=0.7", "task.assist_per_pose=true", "task.episode_s=6",
                       "task.stage_heights=[0.4, 0.7, 0.75]",
                       'task.reward_weights=[["wheel_force", 4, 2.5, "none"], ["no_fly", "none", "none", -0.2]]',
                       'task.reward_poses=[["height_floor", ["front", "left"]]]', "task.dr.friction=[0.2, 1.5]",
                       "ppo.max_std=0.35", "run.keep_every=7", 'run.eval_backends=["mujoco", "pybullet"]',
                       "ppo.network=paper"], seed=4, terrain="flat", method="ftsr_paper")
    assert (r.ppo.entropy_coef, r.ppo.learning_rate, r.ppo.max_std) == (0.002, 1e-4, 0.35)
    assert (r.task.force.schedule, r.task.force.adapt_low, r.task.force.adapt_high) == ("adaptive", 0.5, 0.7)
    assert r.task.assist_per_pose and r.task.episode_s == 6.0 and r.task.stage_heights == (0.4, 0.7, 0.75)
    assert r.task.reward_weights == (("wheel_force", 4.0, 2.5, None), ("no_fly", None, None, -0.2))
    assert r.task.reward_poses == (("height_floor", ("front", "left")),)
    assert r.task.dr.friction == (0.2, 1.5) and r.run.keep_every == 7
    assert r.run.eval_backends == ("mujoco", "pybullet")
    assert (r.run.seed, r.task.seed, r.task.terrain) == (4, 4, "flat")
    assert r.ppo.network == "paper" and r.ppo.shared_critic is False   # as configs_for pairs them
    # later wins: the flag over --set, --set over the file
    assert resolve(None, ["run.seed=9"], seed=2).run.seed == 2


def test_every_former_option_points_to_a_setting_that_exists():
    from ftsr_bench.cli import build_parser
    from ftsr_bench.recipe import FORMER_OPTIONS, schema
    keys = schema()
    train = next(a for a in build_parser()._actions if hasattr(a, "choices") and a.choices and "train" in a.choices)
    current = {s for a in train.choices["train"]._actions for s in a.option_strings}
    for flag, target in FORMER_OPTIONS.items():
        for key in [t.split("=")[0].strip("(),") for t in target.split(" ")
                    if t.split(".")[0].strip("(") in ("run", "task", "ppo")]:
            assert key in keys, (flag, key)
        assert flag not in current, flag
    assert len(current - {"-h", "--help"}) <= 25


def test_docs_map_every_former_option():
    from ftsr_bench.recipe import FORMER_OPTIONS
    text = (ROOT / "docs" / "config.md").read_text()
    for flag, target in FORMER_OPTIONS.items():
        assert f"| `{flag}` | `{target.split(' ', 1)[0]}`" in text, flag


def _rows(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    timing = lambda k: k.startswith("time/") or k in ("steps_per_s",)   # noqa: E731
    return [{k: v for k, v in r.items() if not timing(k)} for r in rows]


def test_a_run_s_config_json_reproduces_its_progress_to_the_digit(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    r = cli("train", "--num-envs", "8", "--iterations", "3", "--seed", "3", "--terrain", "flat", "--no-progress",
            "--set", "task.force.schedule=adaptive", "--set", "ppo.entropy_coef=0.002", "--set", "task.assist_spread=0.3",
            "--out", a)
    assert r.returncode == 0, r.stderr[-2000:]
    r = cli("train", "--config", a / "config.json", "--no-progress", "--out", b)
    assert r.returncode == 0, r.stderr[-2000:]
    assert _rows(a / "progress.csv") == _rows(b / "progress.csv")
    ca, cb = (json.loads((d / "config.json").read_text()) for d in (a, b))
    assert (ca["task"], ca["ppo"], ca["method"]) == (cb["task"], cb["ppo"], cb["method"])


SHIPPED = json.loads((ROOT / "checkpoints" / "recipes.json").read_text())


@pytest.mark.parametrize("name", sorted(k for k, v in SHIPPED.items() if v["recipe"]))
def test_each_shipped_checkpoint_s_recipe_is_its_configuration(name):
    """The recipe file a shipped checkpoint names resolves to the very task and learner
    configuration the checkpoint was trained with, at its iteration count."""
    from ftsr_bench import checkpoint
    from ftsr_bench.recipe import resolve
    d, task, ppo = checkpoint.load(ROOT / "checkpoints" / name)
    r = resolve(ROOT / SHIPPED[name]["recipe"])
    assert r.method == d["method"] and r.task == task and r.ppo == ppo
    assert r.run.iterations == d["state"]["iteration"] == SHIPPED[name]["iteration"]
    if r.run.init_from:
        assert (ROOT / r.run.init_from).is_file()


def test_every_shipped_checkpoint_names_its_recipe_or_why_not():
    names = {p.name for p in (ROOT / "checkpoints").glob("*.pt")}
    assert set(SHIPPED) == names
    for v in SHIPPED.values():
        assert v["recipe"] or v["why"]


def test_the_hour_recipe_trains_as_its_run_did(tmp_path):
    """Two iterations of configs/ftsr_hour_flat.toml and of the run's own config.json (the run
    the recipe was written from) log the same numbers."""
    a, b = tmp_path / "recipe", tmp_path / "record"
    for src, out in ((ROOT / "configs" / "ftsr_hour_flat.toml", a), (ROOT / "docs/notebook/run_records/h45s12/config.json", b)):
        r = cli("train", "--config", src, "--iterations", "2", "--no-progress", "--out", out)
        assert r.returncode == 0, r.stderr[-2000:]
    assert _rows(a / "progress.csv") == _rows(b / "progress.csv") and len(_rows(a / "progress.csv")) == 2


def test_the_evaluation_protocol_is_the_schema_s_training_only_fields_at_their_defaults():
    """Walks every TaskConfig field: a training-only one is at its default in the protocol's task
    whatever it was in training; the protocol sets its own fields; every other field (the task's
    definition: robot, observation, actions) is kept as trained."""
    from ftsr_bench.config import TaskConfig, training_only_fields
    from ftsr_bench.evaluate import eval_config
    protocol_set = {"backend", "terrain", "num_envs", "seed", "assist", "episode_s", "pose", "balanced_poses",
                    "standing_reset", "unactuated_s", "fixed_command", "student_fraction", "randomize",
                    "spawn_type", "friction_combine", "restitution_combine", "dr", "single_stage"}
    trained = TaskConfig(terrain="flat", stagger_start=True, assist_dropout=0.3, assist_spread=0.3, pose_curriculum=True,
                         rise_starts=0.3, rise_start_capacity=100, rise_start_mirror=True,
                         stage_heights=(0.4, 0.7, 0.75), reward_weights=(("no_fly", None, None, -0.2),),
                         reward_poses=(("height_floor", ("front",)),), idle_s=3.0, episode_success="rose_and_held",
                         assist_motor_speed=2.0, history=3, action_clip=3.0, initial_stage=1,
                         force=dataclasses.replace(TaskConfig().force, schedule="adaptive",
                                                   adapt_statistic="episode_success"),
                         assist_split_below=0.2, stood_reward_stage=2)
    ev = eval_config(trained, "mujoco", "flat", 8, 0)
    marked = training_only_fields()
    assert {"assist_dropout", "rise_starts", "stage_heights", "pose_curriculum", "stagger_start"} <= set(marked)
    for f in dataclasses.fields(TaskConfig):
        if f.name in marked:
            assert getattr(ev, f.name) == marked[f.name], f.name
        elif f.name not in protocol_set:
            assert getattr(ev, f.name) == getattr(trained, f.name), f.name
    for name in marked:   # the test above exercised each mark: the trained value was not the default
        # (the per-pose settings exclude the split settings set here)
        if name not in ("dr", "rise_start_draw", "assist_per_pose"):
            assert getattr(trained, name) != marked[name], name


def test_backends_robots_and_baselines_import_nothing_of_ftsr_bench():
    """One import direction: ftsr_bench uses backends, robots and baselines, never the reverse
    (the terrain lives in backends; methods name their learner)."""
    code = ("import sys, numpy as np, backends, robots, baselines\n"
            "be = backends.make('mujoco', robots.get('wheeled_biped'), 'slope', 2)\n"
            "be.step(np.zeros((2, 8)), np.zeros((2, 2))); be.close()\n"
            "be = backends.make('pybullet', robots.get('wheeled_biped'), 'flat', 2, num_workers=1)\n"
            "be.close(); baselines.get('host')\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'ftsr_bench'))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "[]", r.stdout


def test_every_method_preset_sets_keys_of_the_schema():
    import baselines
    from ftsr_bench.learn import LEARNERS
    from ftsr_bench.recipe import coerce, resolve, schema
    keys = schema()
    for m in baselines.METHODS.values():
        assert set(m.settings) <= set(keys), m.name
        assert m.learner in LEARNERS
        r = resolve(method=m.name)
        for k, v in m.settings.items():
            section, *path = k.split(".")
            obj = getattr(r, section)
            for p in path:
                obj = getattr(obj, p)
            assert obj == coerce(v, keys[k][0], k), (m.name, k)


def test_removed_mechanisms_read_where_off_and_are_refused_where_on(tmp_path):
    """A run record or checkpoint from before the removals (stall step, lift form, withdrawal by
    height, low-help banking, correlated exploration noise, the help shown to the teacher in a
    share of episodes) reads as before where those were off; one that used them is refused with
    the key named; their former options point to why."""
    import tomllib

    from ftsr_bench import checkpoint
    from ftsr_bench.recipe import RecipeError, resolve
    old = json.loads((ROOT / "docs/notebook/run_records/h45s12/config.json").read_text())
    assert old["task"]["force"]["adapt_stall"] == 0 and old["task"]["force"]["form"] == "wrench"
    assert resolve(ROOT / "docs/notebook/run_records/h45s12/config.json").task.force.schedule == "adaptive"
    for key, value in (("adapt_stall", 150), ("form", "lift"), ("withdraw", "height")):
        bad = json.loads(json.dumps(old))
        bad["task"]["force"][key] = value
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(RecipeError, match=f"sets task.force.{key} = {value!r}, a mechanism removed"):
            resolve(tmp_path / "bad.json")
    noisy = json.loads((ROOT / "docs/notebook/run_records/n21/config.json").read_text())
    assert noisy["ppo"]["noise_correlation"] == 0.9
    with pytest.raises(RecipeError, match="sets ppo.noise_correlation = 0.9, a mechanism removed"):
        resolve(ROOT / "docs/notebook/run_records/n21/config.json")
    noisy["ppo"]["noise_correlation"] = 0.0
    (tmp_path / "white.json").write_text(json.dumps(noisy))
    assert resolve(tmp_path / "white.json").ppo.desired_kl == 0.02
    mixed = ROOT / "docs/notebook/run_records/cm22/config.json"   # the help shown to the teacher in half the episodes
    assert json.loads(mixed.read_text())["task"]["assist_shown_share"] == 0.5
    with pytest.raises(RecipeError, match="sets task.assist_shown_share = 0.5, a mechanism removed"):
        resolve(mixed)
    for record, key, value in (("sr24", "assist_split_on_rise", 0.25), ("pp27", "assist_pose_pressure", True)):
        with pytest.raises(RecipeError, match=f"sets task.{key} = {value!r}, a mechanism removed"):
            resolve(ROOT / f"docs/notebook/run_records/{record}/config.json")
    pressed = json.loads((ROOT / "docs/notebook/run_records/pp27/config.json").read_text())
    pressed["task"]["assist_pose_pressure"] = False
    (tmp_path / "pressed.json").write_text(json.dumps(pressed))
    with pytest.raises(RecipeError, match=r"sets task.assist_off_at = \[0.1, 0.35\], a mechanism removed"):
        resolve(tmp_path / "pressed.json")
    d, task, ppo = checkpoint.load(ROOT / "checkpoints/ftsr_hour_flat_s12.pt")   # saved with them, off
    assert task.force.schedule == "adaptive"
    text = (ROOT / "configs" / "ftsr_hour_flat.toml").read_text()
    assert "adapt_stall" not in tomllib.loads(text)["task"]["force"]
    r = cli("train", "--adapt-stall", "100", "--out", tmp_path / "x")
    assert r.returncode == 2 and "option --adapt-stall was removed with the stall step, measured not to help" in r.stderr
