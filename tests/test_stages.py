"""A run's further stages (`run.stages`, recipe.Stage): the default recipe's terrain stage, the
switch at its iteration, its record, and an exact resume on either side of it."""
import csv
import json

import pytest
import torch

from ftsr_bench import checkpoint
from ftsr_bench.cli import main

STAGE = ('run.stages=[{from_iteration=3, settings={"task.terrain"="slope+steps", "task.rise_starts"=0.0, '
         '"ppo.learning_rate"=1e-5, "task.force.adapt_start"=0.0, "run.eval_terrain"="slope"}}]')
SMALL = ["--method", "ftsr", "--num-envs", "8", "--seed", "3", "--no-progress", "--eval-every", "2",
         "--set", "ppo.num_steps=8", "--set", "ppo.compile_update=false", "--set", "run.eval_episodes=4",
         "--set", "run.checkpoint_every=1", "--set", "run.keep_every=1", "--set", STAGE]


def _train(out, iterations, *extra):
    assert main(["train", *SMALL, "--iterations", str(iterations), "--out", str(out), *extra]) == 0


def _rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if not k.startswith("time/") and k not in ("steps_per_s", "train_minutes")}
                for r in csv.DictReader(f)]


def test_a_stage_switches_the_task_at_its_iteration_and_is_recorded(tmp_path):
    _train(tmp_path / "a", 5)
    before, after = (checkpoint.load(tmp_path / "a" / f"checkpoint_{i:05d}.pt") for i in (2, 3))
    # the checkpoint of iteration 3 is the one the switch happened before: still stage 0's
    assert before[1].terrain == after[1].terrain == "flat" and before[1].rise_starts == 0.3
    d4, task4, ppo4 = checkpoint.load(tmp_path / "a" / "checkpoint_00004.pt")
    assert (task4.terrain, task4.rise_starts, task4.force.adapt_start, ppo4.learning_rate) == \
        ("slope+steps", 0.0, 0.0, 1e-5)
    assert d4["extra"]["stages_entered"] == 1 and "stages_entered" not in after[0]["extra"]
    # the iteration count and the env steps go on across the switch
    assert d4["state"]["iteration"] == 4 and d4["state"]["total_steps"] == 4 * 8 * 8
    rows = list(csv.DictReader(open(tmp_path / "a" / "eval.csv")))
    assert [(r["iteration"], r["terrain"]) for r in rows] == [("2", "flat"), ("4", "slope"), ("5", "slope")]
    stages = json.loads((tmp_path / "a" / "config.json").read_text())["run"]["stages"]
    assert stages == [{"from_iteration": 3, "settings": {"task.terrain": "slope+steps", "task.rise_starts": 0.0,
                                                         "ppo.learning_rate": 1e-5, "task.force.adapt_start": 0.0,
                                                         "run.eval_terrain": "slope"}}]
    # the help is off in the stage: no force on any env in its iterations
    prog = list(csv.DictReader(open(tmp_path / "a" / "progress.csv")))
    assert [float(r["force/scale"]) for r in prog[3:]] == [0.0, 0.0] and float(prog[0]["force/scale"]) > 0


@pytest.mark.parametrize("stop", [2, 4])
def test_a_resume_before_or_inside_a_stage_is_the_run_unbroken(tmp_path, stop):
    _train(tmp_path / "whole", 5)
    _train(tmp_path / "cut", stop)
    _train(tmp_path / "cut", 5, "--resume")
    assert _rows(tmp_path / "whole" / "progress.csv") == _rows(tmp_path / "cut" / "progress.csv")
    assert _rows(tmp_path / "whole" / "eval.csv") == _rows(tmp_path / "cut" / "eval.csv")
    a, b = (checkpoint.load(tmp_path / d / "checkpoint_last.pt")[0]["state"]["policy"] for d in ("whole", "cut"))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_bad_stages_are_one_line_errors():
    from ftsr_bench.recipe import RecipeError, resolve
    for sets, needle in (
            ('run.stages=[{from_iteration=0, settings={"task.terrain"="slope"}}]', "from_iteration = 0 is not valid"),
            ('run.stages=[{from_iteration=5, settings={"task.terain"="slope"}}]', "unknown setting 'task.terain'"),
            ('run.stages=[{from_iteration=5, settings={"run.iterations"=9}}]', "setting run.iterations is the whole run's"),
            ('run.stages=[{from_iteration=5, settings={}}]', "valid: a table of one or more"),
            ('run.stages=[{from_iteration=5}]', "valid: a table with from_iteration and settings"),
            ('run.stages=[{from_iteration=5, settings={"task.terrain"="mixed"}}]', "task.terrain 'mixed' is not valid"),
            ('run.stages=[{from_iteration=5, settings={"ppo.clip"=0.1}}, {from_iteration=5, settings={"ppo.clip"=0.2}}]',
             "run.stages = ")):
        with pytest.raises(RecipeError, match=needle.replace("(", r"\(").replace("[", r"\[")):
            resolve(sets=[sets], method="ftsr")


def test_the_default_recipe_is_the_hour_recipe_with_two_changes_then_the_terrain_stage():
    """`--method ftsr` alone trains what configs/ftsr_hour_flat.toml trains with the help in the
    critics' input only and stage 1's orientation credit by height, on flat ground to iteration
    2,500, then slopes and steps; the paper's configuration stays as `ftsr_paper`."""
    import dataclasses
    from pathlib import Path

    from ftsr_bench.recipe import resolve
    root = Path(__file__).resolve().parents[1]
    hour, default = resolve(root / "configs" / "ftsr_hour_flat.toml"), resolve(method="ftsr", seed=12)
    assert hour.task.assist_observed == "teacher" and hour.task.reward_weights == ()
    changed = dataclasses.replace(hour.task, assist_observed="critic", reward_weights=(
        ("orientation", -2.6, None, -10.0), ("orientation_at_height", None, -2.8, None)))
    force = lambda t: {**t.__dict__, "force": {**t.force.__dict__, "t_tag": 0}}   # noqa: E731 - t_tag: the time schedule's
    assert force(changed) == force(default.task) and hour.ppo == default.ppo
    assert (default.run.iterations, default.run.init_from, default.run.reset_std) == \
        (4000, "checkpoints/walk_pretrain_wheeled_biped.pt", 0.3)
    stage, = default.run.stages
    assert stage.from_iteration == 2500 and hour.run.iterations == 2100
    assert stage.settings["task.terrain"] == "slope+steps" and stage.settings["task.force.adapt_start"] == 0.0
    paper = resolve(method="ftsr_paper")
    assert paper.task.force.schedule == "time" and paper.run.init_from is None and paper.run.stages == ()


def test_the_stand_candidate_is_the_default_with_h2_at_0_74_and_r_w_once_stood_on_terrain():
    """configs/ftsr_stand.toml changes h2 (stage 1's target) for the whole run and adds
    task.stood_reward_stage = 2 to the terrain stage, and nothing else."""
    import dataclasses
    from pathlib import Path

    from ftsr_bench.recipe import resolve
    root = Path(__file__).resolve().parents[1]
    cand, default = resolve(root / "configs" / "ftsr_stand.toml", seed=30), resolve(method="ftsr", seed=30)
    assert default.task.stage_heights == (0.4, 0.7, 0.75) and cand.task.stage_heights == (0.4, 0.74, 0.75)
    assert dataclasses.replace(cand.task, stage_heights=default.task.stage_heights) == default.task
    assert cand.task.stood_reward_stage is None and cand.ppo == default.ppo
    (stage,), (default_stage,) = cand.run.stages, default.run.stages
    assert stage.from_iteration == default_stage.from_iteration
    assert stage.settings == {**default_stage.settings, "task.stood_reward_stage": 2}
    assert dataclasses.replace(cand.run, stages=default.run.stages) == default.run


def test_the_stage_in_docs_config_md_is_the_default_recipe_s(tmp_path):
    from pathlib import Path

    from ftsr_bench.recipe import resolve
    text = (Path(__file__).resolve().parents[1] / "docs" / "config.md").read_text()
    block = text.split("## Stages", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    (tmp_path / "r.toml").write_text('method = "ftsr"\n' + block)
    assert resolve(tmp_path / "r.toml").run.stages == resolve(method="ftsr").run.stages


def test_each_pose_s_unassisted_success_is_logged(tmp_path):
    """progress.csv has unassisted_success/POSE (the dropout episodes of each pose that ended in
    the rollout; NaN where none did), the column the per-seed milestones read."""
    import math
    out = tmp_path / "u"
    assert main(["train", "--method", "ftsr_paper", "--terrain", "flat", "--num-envs", "16", "--iterations", "3",
                 "--no-progress", "--set", "task.episode_s=1.0", "--set", "task.assist_dropout=1.0",
                 "--set", "ppo.num_steps=24", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "progress.csv")))
    values = [float(r[f"unassisted_success/{p}"]) for r in rows for p in ("front", "back", "left", "right")]
    ended = [v for v in values if not math.isnan(v)]
    assert ended and all(0.0 <= v <= 1.0 for v in ended)
    # the pooled figure is the per-pose ones' episode-weighted mean: between their least and most
    for r in rows:
        per_pose = [float(r[f"unassisted_success/{p}"]) for p in ("front", "back", "left", "right")]
        per_pose = [v for v in per_pose if not math.isnan(v)]
        if per_pose:
            assert min(per_pose) <= float(r["unassisted_episode_success"]) <= max(per_pose)
