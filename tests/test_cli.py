import argparse
import contextlib
import io
import json
import pickle
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "ftsr_bench.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def cli_in_process(*args):
    """`main(args)` in this process: (exit code, stderr, warnings a subprocess would print).

    A subprocess spends ~3 s importing torch, MuJoCo and PyBullet; the table of bad inputs below
    has ~50 rows. Warnings are recorded, not printed here, so they are returned: in a subprocess
    each would be an extra stderr line (Deprecation and Resource warnings excepted: hidden there by
    default; a ResourceWarning may also come from any earlier test's garbage).
    """
    from ftsr_bench.cli import main
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = main(list(args))
        except SystemExit as e:   # argparse's errors
            code = e.code
    hidden = (DeprecationWarning, PendingDeprecationWarning, ResourceWarning)   # a subprocess's default filters
    shown = [f"{w.category.__name__}: {w.message}" for w in caught if not issubclass(w.category, hidden)]
    return code, err.getvalue(), shown


@pytest.mark.parametrize("args,needle", [
    (["bench-sim", "--robot", "atlas"], "valid choices: wheeled_biped, g1_23dof"),
    (["bench-sim", "--backend", "mujocoo"], "valid choices: mujoco, pybullet"),
    (["train", "--terrain", "lava"], "valid choices: flat, slope, steps, discrete, rough, mixed"),
    (["eval", "--checkpoint", "x.pt", "--terrain", "flat+lava"], "or distinct types joined by '+'"),
    (["eval", "--checkpoint", "x.pt", "--restitution-combine", "max"], "valid choices: average, robot"),
    (["train", "--set", "task.force.schedule=linear"], "task.force.schedule 'linear' is not valid; valid choices: time, adaptive"),
    (["train", "--set", "task.force.adapt_low=0.6", "--set", "task.force.adapt_high=0.2"], "adapt_low"),
    (["train", "--set", "ppo.update_precision=fp16"], "valid: float32, bfloat16"),
    (["train", "--method", "magic"], "valid choices: ftsr"),
    (["train", "--num-envs", "0"], "out of range"),
    (["train", "--set", "ppo.entropy_coef=-0.1"], "ppo.entropy_coef"),
    (["train", "--set", "ppo.desired_kl=0"], "ppo.desired_kl = 0.0 is not valid; valid: > 0"),
    (["train", "--eval-every", "-5"], "eval-every -5 out of range"),
    (["train", "--set", "ppo.epochs=0"], "ppo.epochs/minibatches = (0, 4) is not valid; valid: >= 1"),
    (["train", "--set", "ppo.num_steps=0"], "ppo.num_steps = 0 is not valid; valid: 1..10000"),
    (["train", "--set", "ppo.num_steps=2.5"], "setting ppo.num_steps = 2.5 is not valid; valid: an integer"),
    (["train", "--set", "ppo.imitation_coef=-1"], "ppo.imitation_coef = -1.0 is not valid; valid: >= 0 (0 = off)"),
    (["train", "--method", "ftsr_paper", "--set", "task.assist_per_pose=true", "--iterations", "1"],
     "assist_per_pose True is not valid"),
    (["train", "--method", "ftsr_paper", "--set", "task.assist_split_below=0.2", "--iterations", "1"],
     "assist_split_below 0.2 is not valid"),
    (["train", "--terrain", "slope", "--iterations", "1"],   # the default recipe's rise bank is for flat ground
     "task.terrain 'slope' is not valid; valid choices: flat (rise_starts > 0"),
    (["train", "--set", "task.assist_per_pose=yes"], "setting task.assist_per_pose = 'yes' is not valid; valid: true/false"),
    (["train", "--set", "ppo.imitation_pose_draw=pose"], "valid: equal, size"),
    (["train", "--set", "ppo.imitation_coef=1", "--set", "ppo.imitation_pose_draw=size", "--iterations", "1"],
     "imitation_pose_draw = 'size' is not valid; valid: 'equal' unless imitation_per_pose"),
    (["train", "--set", "task.force.adapt_stall=100", "--iterations", "1"],
     "unknown setting 'task.force.adapt_stall'"),
    (["train", "--set", "task.stage_heights=[0.4, 0.3, 0.75]"], "stage_heights"),
    (["train", "--set", "task.stage_heights=[0.4, 0.7]"],
     "setting task.stage_heights = [0.4, 0.7] is not valid; valid: a list of 3 (a number, a number, a number) or none"),
    (["train", "--set", 'task.reward_weights=[["wheel", 1, 2, 3]]'], "wheel"),
    (["train", "--set", "ppo.symmetry=mirror"], "valid: none, augment"),
    (["train", "--set", "task.rise_starts=1.5"], "rise_starts"),
    (["train", "--set", "task.rise_starts=0.3", "--terrain", "mixed", "--iterations", "1"],
     "terrain 'mixed' is not valid; valid choices: flat"),
    (["train", "--set", "task.rise_start_draw=top"], "rise_start_draw"),
    (["train", "--set", "task.episode_success=final"], "episode_success"),
    (["train", "--set", "run.eval_terrain=lava"], "run.eval_terrain = 'lava' is not valid; valid: a terrain name"),
    (["train", "--set", 'run.eval_backends=["mujoco", "bullet"]'],
     "run.eval_backends = ('mujoco', 'bullet') is not valid; valid: none, or distinct names among mujoco, pybullet"),
    (["train", "--method", "ftsr_paper", "--set", "run.reset_std=0.3", "--iterations", "1"], "needs init_from"),
    (["train", "--set", "run.reset_std=[0.3, 5]"], "run.reset_std = (0.3, 5.0) is not valid; valid: none, or one or per-joint values in 0.05..2.0"),
    (["train", "--set", "run.reset_std=[0.3, 0.9]", "--init-from", "checkpoints/walk_pretrain_wheeled_biped.pt",
      "--iterations", "1", "--out", "{tmp}/new"], "has 2 values; valid: one, or 8"),
    (["train", "--robot", "g1_23dof", "--init-from", "checkpoints/walk_pretrain_wheeled_biped.pt", "--iterations", "1",
      "--out", "{tmp}"], "is a 'wheeled_biped' checkpoint, not one of robot 'g1_23dof'"),
    (["train", "--set", 'run.stages=[{from_iteration=9, settings={"task.terain"="slope"}}]'],
     "unknown setting 'task.terain'; closest: task.terrain"),
    # the settings interface as a new user meets it
    (["train", "--set", "task.forse.adapt_low=0.2"],
     "unknown setting 'task.forse.adapt_low'; closest: task.force.adapt_low"),
    (["train", "--set", "entropy_coef=0.01"], "unknown setting 'entropy_coef'; closest: ppo.entropy_coef"),
    (["train", "--set", "ppo.entropy_coef"], "--set 'ppo.entropy_coef' is not KEY=VALUE"),
    (["train", "--set", "task.seed=3"], "setting task.seed is set by run.seed; valid: --set run.seed=VALUE"),
    (["train", "--config", "{tmp}/missing.toml"], "recipe '{tmp}/missing.toml' does not exist"),
    (["train", "--config", "{tmp}"], "recipe '{tmp}' does not exist; valid: a file"),
    (["train", "--entropy-coef", "0.002"],
     "option --entropy-coef was replaced by a setting: --set ppo.entropy_coef=VALUE (docs/config.md"),
    (["train", "--pose-curriculum"], "option --pose-curriculum was replaced by a setting: --set task.pose_curriculum=true"),
    (["train", "--adapt-band=0.3,0.5"], "--set task.force.adapt_low=VALUE"),
    (["config", "show", "--set", "ppo.learning_rat=1e-4"], "unknown setting 'ppo.learning_rat'; closest: ppo.learning_rate"),
    (["fork", "--checkpoint", "checkpoints/ftsr_hour_flat_s12.pt", "--set", "run.iterations=5", "--out", "{tmp}/f"],
     "setting run.iterations is the run's, not the checkpoint's"),
    (["fork", "--checkpoint", "checkpoints/ftsr_hour_flat_s12.pt", "--set", "task.assist_dropot=0.1", "--out", "{tmp}/f"],
     "unknown setting 'task.assist_dropot'; closest: task.assist_dropout"),
    (["eval", "--checkpoint", "x.pt", "--episodes", "-3"], "out of range"),
    (["render", "--pose", "upside", "--out", "x.webm"], "valid choices: front, back, left, right"),
    (["render", "--level", "0", "--out", "x.webm"], "level 0 out of range; valid: 1..4"),
    (["render", "--terrain", "slope", "--level", "5", "--out", "{tmp}/x.webm"], "level 5 out of range; valid: 1..4"),
    (["render", "--terrain", "mixed", "--level", "2", "--out", "{tmp}/x.webm"], "needs a one-type terrain, not 'mixed'"),
    (["eval", "--checkpoint", "/nonexistent/ckpt.pt"], "does not exist"),
    (["eval", "--checkpoint", "checkpoints"], "'checkpoints' is a directory; valid: a checkpoint file"),
    # an output path where a directory stands: refused before the work, not by the final rename
    (["eval", "--checkpoint", "checkpoints/ftsr_wheeled_biped.pt", "--json", "{tmp}"],
     "argument --json: json '{tmp}' is a directory; valid: a file path"),
    (["render", "--checkpoint", "checkpoints/ftsr_wheeled_biped.pt", "--out", "{tmp}"], "out '{tmp}' is a directory"),
    (["bench-sim", "--json", "{tmp}"], "json '{tmp}' is a directory"),
    (["render", "--checkpoint", "checkpoints/ftsr_wheeled_biped.pt", "--robot", "g1_23dof", "--out", "{tmp}/x.webm"],
     "is a 'wheeled_biped' policy, not one of robot 'g1_23dof'; valid: --robot wheeled_biped or no --robot"),
    (["export", "--checkpoint", "checkpoints/ftsr_wheeled_biped.pt", "--out", "{tmp}/policy.onnx"],
     "does not fit format 'torchscript'; valid: a path ending in .pt or .ts, or --format onnx for .onnx"),
    (["export", "--checkpoint", "checkpoints/ftsr_wheeled_biped.pt", "--format", "onnx", "--out", "{tmp}/policy.txt"],
     "does not fit format 'onnx'; valid: a path ending in .onnx"),
    (["compare", "--methods", "ftsr,ftsr", "--out", "{tmp}"], "method 'ftsr' given twice in 'ftsr,ftsr'; valid: distinct names"),
    (["compare", "--terrains", "flat,slope,flat", "--out", "{tmp}"], "terrain 'flat' given twice"),
    # G1 in PyBullet is unstable (no joint armature there): refused before any work, not trained on
    (["compare", "--robot", "g1_23dof", "--backends", "mujoco,pybullet", "--out", "{tmp}"],
     "backend 'pybullet' is not valid for robot 'g1_23dof'; valid choices: mujoco"),
    (["bench-sim", "--robot", "g1_23dof", "--backend", "pybullet", "--json", "{tmp}/b.json"],
     "backend 'pybullet' is not valid for robot 'g1_23dof'; valid choices: mujoco"),
    (["train", "--robot", "g1_23dof", "--backend", "pybullet", "--iterations", "1", "--out", "{tmp}/g1"],
     "backend 'pybullet' is not valid for robot 'g1_23dof'; valid choices: mujoco"),
    (["train", "--robot", "g1_23dof", "--eval-every", "1", "--set", "run.eval_backends=[\"mujoco\", \"pybullet\"]", "--iterations", "1",
      "--out", "{tmp}/g1"], "backend 'pybullet' is not valid for robot 'g1_23dof'; valid choices: mujoco"),
    (["compare", "--set", "ppo.entropy_cof=0.1", "--out", "{tmp}/c"], "unknown setting 'ppo.entropy_cof'; closest: ppo.entropy_coef"),
    (["compare", "--config", "{tmp}/missing.toml", "--out", "{tmp}/c"], "compare recipe '{tmp}/missing.toml' does not exist"),
    (["compare", "--methods", "ftsr", "--set", "task.terrain=mixed", "--out", "{tmp}/c"],
     "task.terrain 'mixed' is not valid; valid choices: flat (rise_starts > 0"),
    (["compare", "--address", "10.0.0.1:6379", "--out", "{tmp}"],
     "address '10.0.0.1:6379' is for a Ray cluster; valid: --address with --executor ray"),
    (["eval", "--checkpoint", "{tmp}"], "is a directory; valid: a checkpoint file, e.g. '{tmp}/checkpoint_last.pt'"),
])
def test_bad_input_one_line_exit_2(args, needle, tmp_path):
    if any("{tmp}" in a for a in args):   # a run directory to resume: the shipped checkpoint as its last one
        import shutil
        shutil.copy("checkpoints/ftsr_wheeled_biped.pt", tmp_path / "checkpoint_last.pt")
        args = [a.replace("{tmp}", str(tmp_path)) for a in args]
        needle = needle.replace("{tmp}", str(tmp_path))
    if args[:1] == ["train"]:   # were a row accepted, it trains one iteration, not the default 800
        args = args + (["--iterations", "1"] if "--iterations" not in args else []) + \
            (["--out", str(tmp_path / "accepted")] if "--out" not in args else [])
    code, stderr, shown = cli_in_process(*args)
    assert code == 2, stderr
    lines = [l for l in stderr.strip().splitlines() if l.strip()]
    assert len(lines) == 1 and needle in lines[0], stderr
    assert not shown, shown
    assert not (tmp_path / "config.json").exists()   # nothing written
    assert not list(tmp_path.glob("*.webm"))          # nor a video, half-written or whole
    assert not list(tmp_path.glob("policy*")) and not (tmp_path / "cells").exists()   # nor an export, nor cells


def test_an_error_whose_text_starts_with_a_newline_still_names_its_reason(monkeypatch):
    # e.g. a worker's traceback text: the line printed is the first with words on it
    import ftsr_bench.cli as cli_mod

    def fail(args):
        raise RuntimeError("\n  the reason\nTraceback (most recent call last): ...")
    monkeypatch.setattr(cli_mod, "_dispatch", fail)
    code, stderr, _ = cli_in_process("bench-sim")
    assert code == 2 and stderr == "ftsr-bench: error: the reason\n"


@pytest.mark.parametrize("args,needle", [
    (["train", "--terrain", "lava"], "valid choices: flat, slope"),                    # argparse's error
    (["train", "--method", "ftsr_paper", "--set", "run.reset_std=0.3", "--iterations", "1"], "needs init_from"),   # a config's error
])
def test_console_script_bad_input_one_line_exit_2(args, needle, tmp_path):
    # the installed `ftsr-bench` (what `make demo` runs), in a fresh process: its imports print nothing
    script = Path(sys.executable).with_name("ftsr-bench")
    assert script.exists(), f"{script}: the package's console script is not installed"
    r = subprocess.run([str(script), *args, "--out", str(tmp_path / "run")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ftsr-bench: error: ") and needle in lines[0], r.stderr
    assert not (tmp_path / "run").exists()


def _truncated_shipped_checkpoint():
    shipped = Path(__file__).resolve().parents[1] / "checkpoints" / "ftsr_wheeled_biped.pt"
    return shipped.read_bytes()[:300_000]


UNPICKLER_REFUSED = r"\(the safe unpickler refused it: Unsupported operand \d+\)"


@pytest.mark.parametrize("content,reason", [
    # text: the safe unpickler's reason, not its paragraph of advice
    (lambda: b"not a checkpoint at all", UNPICKLER_REFUSED),
    # cut short: the archive's reason, none of torch's miniz advice after it
    (_truncated_shipped_checkpoint,
     r"\(PytorchStreamReader failed reading zip archive: failed finding central directory\)"),
    # a plain pickle (protocol 4 or 5) once printed torch's protocol warning before our error
    (lambda: pickle.dumps([1, 2, 3]), UNPICKLER_REFUSED),
], ids=["text", "truncated", "plain-pickle"])
def test_corrupt_checkpoint_one_line_exit_2(tmp_path, content, reason):
    p = tmp_path / "c.pt"
    p.write_bytes(content())
    r = cli("eval", "--checkpoint", str(p), "--json", str(tmp_path / "out.json"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert re.search(r"is corrupt or not an ftsr-bench checkpoint " + reason + "$", lines[0]), lines
    assert not (tmp_path / "out.json").exists()     # nothing written half-way


def test_bench_sim_json(tmp_path):
    out = tmp_path / "b.json"
    r = cli("bench-sim", "--num-envs", "8", "--steps", "20", "--json", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    for k in ("raw_steps_per_s", "backend_steps_per_s", "env_steps_per_s", "ratio"):
        assert d[k] > 0
    assert "backend / raw" in r.stdout


def test_every_flag_has_help_with_its_choices_default_and_range():
    """`--help` of every command says what each flag is; a flag of named choices lists them, and a
    flag with a default or a numeric range states it (from the parser itself, so it cannot drift)."""
    from ftsr_bench.cli import build_parser
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert set(commands) == {"demo", "train", "config", "fork", "eval", "render", "bench-sim", "consistency",
                             "export", "compare"}
    for name, sub in commands.items():
        for action in sub._actions:
            if action.option_strings and action.dest != "help":
                assert action.help and action.help.strip(), f"{name} {action.option_strings[-1]} has no help"
    helps = {name: " ".join(sub.format_help().split()) for name, sub in commands.items()}
    assert "--backend {mujoco,pybullet} simulator (default: mujoco)" in helps["eval"]
    assert "--pose {front,back,left,right}" in helps["eval"]
    assert "(default: 200; valid 1..100000)" in helps["eval"]              # --episodes
    assert "task.num_envs: parallel training envs (default 512) (valid 1..65536)" in helps["train"]
    assert "{onnx,torchscript}" in helps["export"] and "(default: torchscript)" in helps["export"]
    # a help that states its default itself is not given a second one
    assert "(default 512) (default" not in helps["train"] and "(default: 512" not in helps["train"]
    # store_true flags have no default to state
    assert "--standing start standing (balance test of a warm start) --" in helps["eval"]
