"""Videos, export, compare: the workflow a user runs."""
import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftsr_bench.task import FallRecoveryTask
from ftsr_bench.video import render_episode


def _decode(path):
    import cv2
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    return frames, fps


@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_render_webm_decodes_and_is_not_blank(backend, tmp_path):
    out = render_episode(None, backend, "back", tmp_path / f"{backend}.webm", seconds=1.0, width=160, height=120)
    frames, fps = _decode(out)
    assert len(frames) == 25 and fps == pytest.approx(25)
    assert all(f.shape == (120, 160, 3) for f in frames)
    assert all(f.std() > 5 for f in frames)
    assert out.read_bytes()[:4] == b"\x1a\x45\xdf\xa3"   # EBML header: a Matroska/WebM file
    assert b"V_VP9" in out.read_bytes()[:4096]             # the codec browsers play (the README says VP9)


def test_render_and_pybullet_eval_print_nothing_on_stderr(tmp_path):
    """A clean run says what it wrote and nothing else: no C library's lines on stderr
    (OpenCV's FFmpeg note on the WebM fourcc; pybullet's build time, once per process)."""
    script = Path(sys.executable).with_name("ftsr-bench")
    out = tmp_path / "v.webm"
    r = subprocess.run([str(script), "render", "--backend", "pybullet", "--seconds", "0.5", "--width", "64",
                        "--height", "64", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stderr == "" and r.stdout == f"wrote {out}\n", (r.stdout, r.stderr)
    assert out.read_bytes()[:4] == b"\x1a\x45\xdf\xa3"
    r = subprocess.run([str(script), "eval", "--checkpoint", "checkpoints/ftsr_wheeled_biped.pt", "--backend",
                        "pybullet", "--episodes", "4", "--num-envs", "4"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "pybullet flat, 4 episodes" in r.stdout and "success" in r.stdout and "from back" in r.stdout


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is installed by .ci/run")
@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_webm_plays_in_headless_chromium(tmp_path, backend):
    render_episode(None, backend, "front", tmp_path / "v.webm", seconds=2.0, width=160, height=120)
    page = tmp_path / "p.html"
    page.write_text("""<html><body><video id=v src="v.webm" muted autoplay></video><pre id=o>pending</pre>
<script>const v=document.getElementById('v');
v.addEventListener('loadedmetadata',()=>{document.getElementById('o').textContent=
'duration='+v.duration+' width='+v.videoWidth+' height='+v.videoHeight;});
v.addEventListener('error',()=>{document.getElementById('o').textContent='error '+v.error.code;});
</script></body></html>""")
    r = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                        "--disable-background-networking", "--disable-component-update", "--disable-sync",
                        "--autoplay-policy=no-user-gesture-required", f"--user-data-dir={tmp_path / 'ud'}",
                        "--allow-file-access-from-files", "--virtual-time-budget=8000", "--dump-dom",
                        page.as_uri()], capture_output=True, text=True, timeout=120)
    assert "duration=" in r.stdout, r.stdout[-500:] + r.stderr[-500:]
    text = r.stdout.split("duration=")[1].split("<")[0]
    dur = float(text.split()[0])
    assert abs(dur - 2.0) < 0.15
    assert "width=160" in text and "height=120" in text


def test_grid_video_puts_backends_side_by_side(tmp_path):
    from ftsr_bench.video import render_grid
    out = render_grid([{"backend": "mujoco", "pose": "back", "label": "mujoco"},
                       {"backend": "pybullet", "pose": "back", "label": "pybullet"}],
                      tmp_path / "grid.webm", seconds=0.5, width=120, height=90)
    frames, _ = _decode(out)
    assert len(frames) == 13 and frames[0].shape == (90, 240, 3)
    assert frames[0][:, :120].std() > 5 and frames[0][:, 120:].std() > 5   # both halves show a scene


def test_level_task_starts_the_robot_on_that_slope():
    """`render --level L`: the env shown spawns on difficulty row L, whose ground inclines at
    20 deg * L / 4 along x (the terrain's slope tiles); the overlay names it."""
    from ftsr_bench.config import TaskConfig
    from ftsr_bench.video import level_task, terrain_label
    for level in (1, 2, 3, 4):
        task, env = level_task(TaskConfig(terrain="slope", num_envs=1, assist="none", pose="back"), level)
        try:
            x, y, _ = task.spawn[env]
            rise = task.terrain.height_at(np.array([x + 0.1, x - 0.1]), np.array([y, y]))
            assert np.degrees(np.arctan((rise[0] - rise[1]) / 0.2)) == pytest.approx(5.0 * level, abs=1e-6)
            assert terrain_label(task, env) == f"slope {5 * level} deg"
        finally:
            task.backend.close()


@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_render_level_shows_the_steeper_ground(backend, tmp_path):
    """The camera follows the env on the chosen row: the 20 deg start does not look like the 5 deg one."""
    first = [_decode(render_episode(None, backend, "back", tmp_path / f"l{lv}.webm", terrain="slope", level=lv,
                                    seconds=0.1, width=160, height=120))[0][0].astype(float) for lv in (1, 4)]
    assert np.abs(first[0] - first[1]).mean() > 5


SHIPPED_VIDEO_SECONDS = {f"{kind}_{pose}_{backend}.webm": secs for kind, secs_by in
                         (("ftsr", {"mujoco": 4, "pybullet": 8}), ("slope20", {"mujoco": 5, "pybullet": 8}))
                         for pose in ("front", "back", "left", "right") for backend, secs in secs_by.items()}
SHIPPED_VIDEO_SECONDS.update({f"walk_pretrain_standing_{b}.webm": 4 for b in ("mujoco", "pybullet")})


def test_shipped_videos_are_the_documented_ones():
    """Every file in videos/ is listed in the videos section of docs/results.md and decodes as
    stated there: VP9 WebM, 320x240, 25 fps, its length in seconds, and no blank frame."""
    root = Path(__file__).resolve().parents[1]
    assert sorted(p.name for p in (root / "videos").glob("*.webm")) == sorted(SHIPPED_VIDEO_SECONDS)
    section = (root / "docs" / "results.md").read_text().split("## Videos")[1].split("\n## ")[0]
    assert section.startswith(" (`videos/`, VP9 WebM, 320x240)"), section[:60]
    for name, secs in SHIPPED_VIDEO_SECONDS.items():
        kind, pose, backend = name.removesuffix(".webm").rsplit("_", 2)
        listed = name if kind == "walk_pretrain" else f"{kind}_{{front,back,left,right}}_{backend}.webm"
        assert f"`{listed}`" in section, listed
        assert b"V_VP9" in (root / "videos" / name).read_bytes()[:4096], name
        frames, fps = _decode(root / "videos" / name)
        assert fps == pytest.approx(25) and len(frames) == 25 * secs, name
        assert frames[0].shape == (240, 320, 3) and min(f.std() for f in frames) > 5, name


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    import baselines
    from ftsr_bench.train import configs_for, train
    out = tmp_path_factory.mktemp("run")
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 16, 2, 0)
    train(m, task_cfg, ppo_cfg, 2, out, progress=False, log=lambda *a: None)
    return out / "checkpoint_last.pt"


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_export_matches_pytorch(tiny_checkpoint, tmp_path, fmt):
    import torch
    from ftsr_bench.evaluate import policy_from_checkpoint
    from ftsr_bench.export import export
    ac, cfg, _, _ = policy_from_checkpoint(tiny_checkpoint)
    rng = np.random.default_rng(0)
    obs = torch.tensor(rng.normal(size=(5, 31)), dtype=torch.float32)
    hist = torch.tensor(rng.normal(size=(5, 155)), dtype=torch.float32)
    with torch.no_grad():
        want = ac.act_student(obs, hist).numpy()
    path = export(tiny_checkpoint, fmt, tmp_path / f"policy.{'pt' if fmt == 'torchscript' else 'onnx'}")
    if fmt == "torchscript":
        got = torch.jit.load(str(path))(obs, hist).detach().numpy()
    else:
        import onnxruntime as ort   # a test dependency (pyproject's [test])
        sess = ort.InferenceSession(str(path))
        got = sess.run(None, {"obs": obs.numpy(), "history": hist.numpy()})[0]
    assert np.allclose(got, want, atol=1e-5)


def test_onnx_export_without_onnx_names_the_extra(tiny_checkpoint, tmp_path, monkeypatch):
    """Without the onnx package (it is the [onnx] extra) the export says what to install, before
    any work, and writes nothing (torch's own error was an ImportError traceback)."""
    from ftsr_bench.export import export
    monkeypatch.setitem(sys.modules, "onnx", None)   # `import onnx` raises ImportError
    with pytest.raises(RuntimeError, match=r"ONNX export needs the onnx package: pip install 'ftsr-bench\[onnx\]'"):
        export(tiny_checkpoint, "onnx", tmp_path / "policy.onnx")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_export_carries_its_contract_and_the_contract_drives_the_robot_as_the_task_does(tiny_checkpoint, tmp_path, fmt):
    """The exported file says how to build its inputs and use its output. Checked against the
    task itself: its observation, rebuilt slot by slot from the simulator state with the
    contract's layout and scales, equals the task's; and the contract's joint law applied to the
    exported action gives the joint targets the task sends the backend."""
    import torch
    import robots
    from ftsr_bench.evaluate import policy_from_checkpoint
    from ftsr_bench.export import export, read_contract
    path = export(tiny_checkpoint, fmt, tmp_path / f"policy.{'pt' if fmt == 'torchscript' else 'onnx'}")
    c = read_contract(path)
    spec = robots.get("wheeled_biped")
    assert c["robot"] == "wheeled_biped" and c["joints"] == list(spec.joint_names) and c["output"]["action"]["shape"] == ["batch", 8]
    assert (c["policy_hz"], c["physics_hz"], c["pd_substeps"]) == (50, 200, 4)
    assert c["inputs"]["obs"]["shape"] == ["batch", 31] and c["inputs"]["history"]["shape"] == ["batch", 155]
    assert c["wheel_joints"] == list(spec.wheel_joints) and c["action_clip"] == 4.0
    assert c["source"]["method"] == "ftsr_paper" and c["source"]["checkpoint"] == Path(tiny_checkpoint).name
    if fmt == "torchscript":   # a file without the contract is named, not a KeyError
        bare = tmp_path / "bare.pt"
        torch.jit.load(str(path)).save(str(bare))
        with pytest.raises(ValueError, match="holds no ftsr_bench contract"):
            read_contract(bare)

    ac, cfg, _, _ = policy_from_checkpoint(tiny_checkpoint)
    task = FallRecoveryTask(dataclasses.replace(cfg, num_envs=2, randomize=False, unactuated_s=0.0))
    sent = {}
    step = task.backend.step
    def recording_step(q, w, *a, **k):
        sent["q"], sent["w"] = q.copy(), w.copy()
        return step(q, w, *a, **k)
    task.backend.step = recording_step
    try:
        obs = task.obs
        for _ in range(3):   # a few steps so that velocities and the previous action are not zero
            with torch.no_grad():
                action = ac.act_student(torch.as_tensor(obs["policy"], dtype=torch.float32),
                                        torch.as_tensor(obs["history"], dtype=torch.float32)).numpy()
            obs, *_ = task.step(action)
        s = task.state
        raw = {"base_ang_vel": s.base_ang_vel, "projected_gravity": task.proj_g, "command": task.commands,
               "joint_vel": s.joint_vel, "previous_action": np.clip(action, -4, 4)}
        idx = {n: i for i, n in enumerate(spec.joint_names)}
        raw["leg_joint_pos_minus_default"] = np.stack(
            [s.joint_pos[:, idx[j]] - spec.default_joint_pos[idx[j]]
             for j in c["inputs"]["obs"]["layout"][3]["joints"]], 1)
        rebuilt = np.zeros_like(obs["policy"])
        for g in c["inputs"]["obs"]["layout"]:
            rebuilt[:, g["start"]:g["start"] + g["size"]] = raw[g["name"]] * np.array(g["scale"])
        assert np.allclose(rebuilt, obs["policy"], atol=1e-6)
        assert np.allclose(obs["history"][:, -31:], obs["policy"])   # the newest frame is obs itself
        # the joint law: legs q* = default + scale * clip(a), wheels v* = scale * clip(a)
        a = np.clip(action, -c["action_clip"], c["action_clip"])
        legs = [idx[j] for j in c["joints"] if j not in c["wheel_joints"]]
        wheels = [idx[j] for j in c["wheel_joints"]]
        q_star = np.array(c["default_joint_pos"]) + np.array(c["action_scale"]) * a
        assert np.allclose(sent["q"][:, legs], q_star[:, legs])
        assert np.allclose(sent["w"], (np.array(c["action_scale"]) * a)[:, wheels])
    finally:
        task.backend.close()


def test_compare_writes_results_and_resumes(tmp_path):
    """A compare recipe file and flags; every cell's result carries its budget and settings, the
    table its per-seed values and IQM intervals, index.json one entry per cell; a rerun reuses
    finished cells, only at the same budget."""
    recipe = tmp_path / "table.toml"
    recipe.write_text('[compare]\nmethods = ["ftsr", "no_force"]\nterrains = "flat,steps"\nepisodes = 4\n\n'
                      '[ppo]\nentropy_coef = 0.003\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ftsr_bench.cli", "compare", "--config", str(recipe), "--iterations", "2",
           "--num-envs", "8", "--set", "task.assist_dropout=0.2", "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    for f in ("results.md", "results.json", "index.json", "success_vs_steps.png"):
        assert (out / f).stat().st_size > 0
    res = json.loads((out / "results.json").read_text())
    rows, cells = res["rows"], res["cells"]
    assert {r["method"] for r in rows} == {"ftsr", "no_force"}
    assert {(r["eval_backend"], r["terrain"]) for r in rows} == {(b, t) for b in ("mujoco", "pybullet")
                                                                for t in ("flat", "steps", "all")}
    ftsr = next(c for c in cells if c["method"] == "ftsr")
    assert ftsr["budget"]["iterations"] == 2 and ftsr["budget"]["num_envs"] == 8 and ftsr["budget"]["env_steps"] == 2 * 8 * 24
    assert ftsr["budget"]["init_from"] == "checkpoints/walk_pretrain_wheeled_biped.pt" and ftsr["budget"]["stages"]
    import hashlib
    warm = Path(__file__).resolve().parents[1] / "checkpoints" / "walk_pretrain_wheeled_biped.pt"
    assert ftsr["budget"]["init_from_sha256"] == hashlib.sha256(warm.read_bytes()).hexdigest()
    assert ftsr["settings"] == {"ppo.entropy_coef": 0.003, "task.assist_dropout": 0.2}
    from ftsr_bench import checkpoint
    _, task, ppo = checkpoint.load(out / "cells" / "ftsr__mujoco__s0" / "checkpoint_last.pt")
    assert (ppo.entropy_coef, task.assist_dropout) == (0.003, 0.2)
    index = json.loads((out / "index.json").read_text())
    assert [(e["method"], e["seed"]) for e in index] == [("ftsr", 0), ("no_force", 0)]
    assert set(index[0]["success"]) == {"mujoco/flat", "mujoco/steps", "pybullet/flat", "pybullet/steps"}
    assert index[0]["episodes"] == 4 and index[0]["eval_seed"] == 777
    # a re-run skips finished cells; removing one cell's result re-runs only that cell
    redo = out / "cells" / "no_force__mujoco__s0" / "result.json"
    redo.unlink()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "1 already done, 1 to run" in r.stdout, r.stderr[-2000:]
    assert redo.exists()   # the cell ran again (a third run would find "2 already done, 0 to run")
    # a finished cell is not reused at another budget
    r = subprocess.run([a if a != "2" else "3" for a in cmd], capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and "ran with iterations 2 (asked 3); valid: the same budget" in r.stderr, r.stderr


def test_the_compare_statistics_are_the_field_s():
    """IQM trims a quarter at each end (rliable: scipy.stats.trim_mean(x, 0.25)); the stratified
    bootstrap resamples within each task; one run has no std."""
    from ftsr_bench.stats import iqm, stratified_bootstrap_ci, summary
    assert iqm([0, 100, 50, 60]) == 55.0 and iqm([1, 2, 3]) == 2.0 and iqm([5, 1, 9, 3, 7, 2, 8, 4]) == 4.75
    assert stratified_bootstrap_ci([[70, 70, 70]]) == (70.0, 70.0)
    lo, hi = stratified_bootstrap_ci([[0, 50, 100]])
    assert 0.0 <= lo < 50.0 < hi <= 100.0
    # stratified: each task keeps its own runs, so two constant tasks give a constant IQM
    assert stratified_bootstrap_ci([[10, 10], [90, 90]]) == (50.0, 50.0)
    one = summary([[42.0]])
    assert one["std"] is None and one["mean"] == one["iqm"] == 42.0 and one["iqm_ci95"] == [42.0, 42.0]


def test_compare_on_a_local_ray_instance(tmp_path):
    """`compare --executor ray` against a local Ray head node started (and stopped) here."""
    pytest.importorskip("ray")
    import os
    import socket
    ray_bin = str(Path(sys.executable).with_name("ray"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    import secrets
    # the test cluster uses token authentication with a throwaway token (Ray >= 2.52)
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32))
    start = subprocess.run([ray_bin, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}",
                            "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats"],
                           capture_output=True, text=True, timeout=180, env=env)
    assert start.returncode == 0, start.stderr[-1500:]
    try:
        cmd = [sys.executable, "-m", "ftsr_bench.cli", "compare", "--methods", "no_force", "--terrains", "flat",
               "--iterations", "1", "--num-envs", "8", "--episodes", "4", "--executor", "ray",
               "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "out")]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
        assert r.returncode == 0, r.stderr[-2000:]
        assert "done (ray)" in r.stdout
        assert json.loads((tmp_path / "out" / "results.json").read_text())["cells"][0]["method"] == "no_force"
    finally:
        subprocess.run([ray_bin, "stop", "--force"], capture_output=True, timeout=120, env=env)


def test_progress_csv_has_each_iteration_once_after_resume(tmp_path):
    """A resume from the checkpoint of iteration 3 re-runs 4 and 5: their old CSV rows and
    TensorBoard events go; a fresh (non-resume) run into the same directory starts a new log."""
    import csv
    from ftsr_bench.train import Logger
    log = Logger(tmp_path, resume=False)
    for it in range(1, 6):
        log.log(it, {"loss": float(it)})
    log.close()
    log = Logger(tmp_path, resume=True, start_iteration=3)
    log.log(4, {"loss": 40.0})
    log.close()
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4] and rows[-1]["loss"] == "40.0"
    # TensorBoard reads the same history: the resumed run's purge_step drops the old 4 and 5
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    acc = EventAccumulator(str(tmp_path / "tb"))
    acc.Reload()
    assert [(e.step, e.value) for e in acc.Scalars("loss")] == [(1, 1.0), (2, 2.0), (3, 3.0), (4, 40.0)]
    log = Logger(tmp_path, resume=False)
    log.log(1, {"loss": 7.0})
    log.close()
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [(r["iteration"], r["loss"]) for r in rows] == [("1", "7.0")]
    acc = EventAccumulator(str(tmp_path / "tb"))
    acc.Reload()
    assert [(e.step, e.value) for e in acc.Scalars("loss")] == [(1, 7.0)]


def test_a_statistic_first_reported_later_gets_its_column(tmp_path):
    """progress.csv's header is the first row's keys; a key that comes later (a statistic with
    nothing to report in the first rollout, or one a resumed run adds) is appended as a column,
    blank in the rows before, not dropped."""
    import csv
    from ftsr_bench.train import Logger
    log = Logger(tmp_path, resume=False)
    log.log(1, {"loss": 7.0})
    log.log(2, {"loss": 8.0, "force/stall_drops": 1.0})
    log.log(3, {"force/stall_drops": 2.0, "loss": 9.0})
    log.close()
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert list(rows[0]) == ["iteration", "loss", "time/train_total_s", "force/stall_drops"]
    assert [(r["iteration"], r["loss"], r["force/stall_drops"]) for r in rows] == [
        ("1", "7.0", ""), ("2", "8.0", "1.0"), ("3", "9.0", "2.0")]


def test_training_time_is_summed_across_a_resume(tmp_path):
    """progress.csv carries the cumulative iteration time (collection + update), the clock of
    "within N minutes of training"; a resume continues it from the checkpoint's row."""
    import csv
    from ftsr_bench.train import Logger
    log = Logger(tmp_path, resume=False)
    for it in range(1, 6):
        log.log(it, {"time/collection": 1.0, "time/update": 0.5})
    log.close()
    log = Logger(tmp_path, resume=True, start_iteration=3)
    assert log.train_time_s == pytest.approx(4.5)
    log.log(4, {"time/collection": 2.0, "time/update": 0.0})
    log.close()
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [float(r["time/train_total_s"]) for r in rows] == [1.5, 3.0, 4.5, 6.5]


def test_rise_start_statistics_reach_progress_csv(tmp_path):
    """The rise bank's statistics pass the learner's filter into progress.csv: the bank's size,
    rises, and the decayed rise-start success of each start-height bin (0.5 before any)."""
    import csv
    import baselines
    from ftsr_bench.rise_starts import HEIGHT_BINS
    from ftsr_bench.train import configs_for, train
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 3, 0, {"task.rise_starts": 0.3})
    train(m, task_cfg, ppo_cfg, 1, tmp_path, progress=False, log=lambda *a: None)
    row = list(csv.DictReader(open(tmp_path / "progress.csv")))[-1]
    bins = [k for k in row if k.startswith("rise_start_success/h")]
    assert len(bins) == HEIGHT_BINS and all(float(row[k]) == 0.5 for k in bins)
    assert "rise_bank/states" in row and "rise_bank/rises" in row


@pytest.mark.parametrize("native", [False, True])
def test_bfloat16_on_a_cpu_without_bf16_is_warned(tmp_path, monkeypatch, native):
    """A bf16 update on a CPU that lacks native bf16 (4x slower there) is said in the log,
    once, before training; on a CPU that has it, nothing is said."""
    import baselines
    import ftsr_bench.train as tr
    monkeypatch.setattr(tr, "cpu_bf16_matmul", lambda: native)
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = tr.configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 1, 0,
                                       {"ppo.update_precision": "bfloat16"})
    said = []
    tr.train(m, task_cfg, ppo_cfg, 1, tmp_path, progress=False, log=said.append)
    warned = [s for s in said if "bfloat16" in s and "avx512_bf16" in s]
    assert len(warned) == (0 if native else 1), said


def test_resume_without_a_checkpoint_says_it_starts_fresh(tmp_path):
    """--resume is resume-or-start: into a directory with no checkpoint_last.pt it trains from
    scratch, and says so once (a mistyped --out would otherwise pass unnoticed); a second
    --resume into the same directory then continues from the checkpoint the first one wrote."""
    import baselines
    import ftsr_bench.train as tr
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = tr.configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 1, 0)
    said = []
    learner = tr.train(m, task_cfg, ppo_cfg, 1, tmp_path / "run", resume=True, progress=False, log=said.append)
    assert learner.iteration == 1
    assert [s for s in said if "starting a fresh run" in s] == [
        f"resume: no {tmp_path / 'run' / 'checkpoint_last.pt'} yet, starting a fresh run"], said
    said.clear()
    learner = tr.train(m, task_cfg, ppo_cfg, 2, tmp_path / "run", resume=True, progress=False, log=said.append)
    assert learner.iteration == 2 and not [s for s in said if "fresh run" in s], said
    assert any(s.startswith("resumed from") and "at iteration 1" in s for s in said), said
    assert not [s for s in said if "differ" in s], said   # the same settings: nothing to say


def test_resume_keeps_the_saved_run_and_says_what_it_ignores(tmp_path):
    """An exact resume continues the run as saved. Settings given differently on the resuming
    call are named (they are not applied); another method cannot resume the run at all."""
    import baselines
    import ftsr_bench.train as tr
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = tr.configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 1, 0)
    tr.train(m, task_cfg, ppo_cfg, 1, tmp_path, progress=False, log=lambda *a: None)
    other_task, other_ppo = tr.configs_for(m, "wheeled_biped", "mujoco", "flat", 16, 1, 3)
    said = []
    learner = tr.train(m, other_task, other_ppo, 2, tmp_path, resume=True, progress=False, log=said.append)
    assert learner.iteration == 2 and learner.num_envs == 8    # the saved run's 8 envs, not 16
    note = [s for s in said if "differ" in s]
    assert len(note) == 1 and "num_envs given 16, saved 8" in note[0] and "seed given 3, saved 0" in note[0], said
    nf = baselines.get("no_force")
    nf_task, nf_ppo = tr.configs_for(nf, "wheeled_biped", "mujoco", "flat", 8, 1, 0)
    with pytest.raises(ValueError, match=r"is a 'ftsr_paper' run; method 'no_force' cannot resume it; valid: --method ftsr_paper"):
        tr.train(nf, nf_task, nf_ppo, 3, tmp_path, resume=True, progress=False, log=lambda *a: None)


def test_periodic_eval_is_the_protocol_on_the_current_policy(tmp_path):
    """--eval-every: eval.csv gets one row per evaluation, and its success is what `ftsr-bench
    eval` reports for the checkpoint of that iteration (same protocol, seed and episodes); a
    resume keeps the rows up to its checkpoint and appends, here on another terrain."""
    import csv
    import baselines
    from ftsr_bench.evaluate import evaluate_checkpoint
    from ftsr_bench.train import configs_for, train
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 16, 3, 0,
                                    {"task.force.schedule": "adaptive", "task.force.adapt_start": 0.0})
    kw = dict(progress=False, log=lambda *a: None, eval_every=1, eval_episodes=8, eval_seed=99,
              checkpoint_every=1)
    train(m, task_cfg, ppo_cfg, 2, tmp_path, init_from="checkpoints/ftsr_wheeled_biped.pt", **kw)
    rows = list(csv.DictReader(open(tmp_path / "eval.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2]
    ref = evaluate_checkpoint(tmp_path / "checkpoint_last.pt", "mujoco", "flat", 8, 99, num_envs=8)
    assert float(rows[-1]["success_rate"]) == round(ref["success_rate"], 4) > 0   # the shipped weights rise
    assert all(float(rows[-1][p]) == round(ref["per_pose_success"][p], 4) for p in ("front", "back", "left", "right"))
    progress = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert float(rows[-1]["train_minutes"]) == round(float(progress[-1]["time/train_total_s"]) / 60, 2)
    train(m, task_cfg, ppo_cfg, 3, tmp_path, resume=True, eval_terrain="slope", **kw)
    rows = list(csv.DictReader(open(tmp_path / "eval.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert [r["terrain"] for r in rows] == ["flat", "flat", "slope"]
    ref = evaluate_checkpoint(tmp_path / "checkpoint_last.pt", "mujoco", "slope", 8, 99, num_envs=8)
    assert float(rows[2]["success_rate"]) == round(ref["success_rate"], 4)
    assert float(rows[2]["train_minutes"]) >= float(rows[1]["train_minutes"])
    assert all(float(r["e_smth"]) > 0 and r["backend"] == "mujoco" for r in rows)
    assert float(rows[2]["e_smth"]) == round(ref["e_smth"], 4)
    # --eval-backends: one row per backend, each that backend's protocol figure
    train(m, task_cfg, ppo_cfg, 4, tmp_path, resume=True, eval_backends=("mujoco", "pybullet"), **kw)
    rows = list(csv.DictReader(open(tmp_path / "eval.csv")))
    assert [(int(r["iteration"]), r["backend"]) for r in rows[3:]] == [(4, "mujoco"), (4, "pybullet")]
    for r in rows[3:]:
        ref = evaluate_checkpoint(tmp_path / "checkpoint_last.pt", r["backend"], "flat", 8, 99, num_envs=8)
        assert float(r["success_rate"]) == round(ref["success_rate"], 4), r["backend"]
        assert float(r["e_engy"]) == round(ref["e_engy"], 4), r["backend"]
    assert rows[3]["train_minutes"] == rows[4]["train_minutes"]


def test_a_resume_keeps_older_eval_rows_and_reads_them_as_flat(tmp_path):
    """eval.csv written before the terrain column: a resume keeps its rows up to the checkpoint,
    marked flat and the training backend (the only ones those versions evaluated on), with the
    motion metrics they did not record left empty, and drops the later ones."""
    import csv
    import baselines
    from ftsr_bench.train import PeriodicEval, configs_for
    m = baselines.get("ftsr_paper")
    task_cfg, _ = configs_for(m, "wheeled_biped", "mujoco", "flat", 16, 3, 0)
    old = [["iteration", "total_steps", "train_minutes", "success_rate", "front", "back", "left", "right"],
           ["50", "614400", "1.5", "2.0", "8.0", "0.0", "0.0", "0.0"],
           ["100", "1228800", "3.0", "5.0", "20.0", "0.0", "0.0", "0.0"],
           ["150", "1843200", "4.5", "8.0", "32.0", "0.0", "0.0", "0.0"]]
    with open(tmp_path / "eval.csv", "w", newline="") as f:
        csv.writer(f).writerows(old)
    PeriodicEval(tmp_path, m, task_cfg, 8, 99, "slope", resume=True, start_iteration=100)
    rows = list(csv.reader(open(tmp_path / "eval.csv")))
    assert rows == [list(PeriodicEval.FIELDS), old[1] + ["flat", "mujoco", "", "", ""],
                    old[2] + ["flat", "mujoco", "", "", ""]]


def test_a_proprioception_only_method_starts_from_a_shipped_checkpoint(tmp_path):
    """A shipped (weights-only) checkpoint keeps its learner config outside the learner state;
    the latent transplant into a proprioception-only learner still finds it, and every actor and
    reward-critic tensor is taken from the source."""
    import baselines
    from ftsr_bench.train import configs_for, train
    m = baselines.get("ppo_force_guidance")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 1, 0)
    learner = train(m, task_cfg, ppo_cfg, 1, tmp_path, init_from="checkpoints/walk_pretrain_wheeled_biped.pt",
                    progress=False, log=lambda *a: None)
    assert not learner.policy.ts and learner.num_costs == 0
    assert not [k for k in learner.warm_start_missing if k.startswith(("actor.", "critics.0."))], \
        learner.warm_start_missing


def test_a_warm_start_at_the_default_learning_rate_is_warned_about(tmp_path):
    """--init-from with the preset's initial learning rate (1e-3) logs the measured first-update
    KL and the remedy; with ppo.learning_rate=1e-4 no warning."""
    import dataclasses
    import baselines
    from ftsr_bench.train import WARM_START_LR_WARN, configs_for, train
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 1, 0)
    assert ppo_cfg.learning_rate > WARM_START_LR_WARN
    for lr, warned in ((ppo_cfg.learning_rate, True), (1e-4, False)):
        lines = []
        train(m, task_cfg, dataclasses.replace(ppo_cfg, learning_rate=lr), 1, tmp_path / str(lr),
              init_from="checkpoints/walk_pretrain_wheeled_biped.pt", progress=False, log=lines.append)
        hits = [ln for ln in lines if ln.startswith("warning: initial learning rate")]
        assert bool(hits) == warned, (lr, lines)
        if warned:
            assert f"{lr:g}" in hits[0] and "ppo.learning_rate=1e-4" in hits[0]


def test_reset_std_sets_each_joints_exploration_from_one_or_per_joint_values(tmp_path):
    """--reset-std with --init-from: one value for every joint, or one per joint in the action
    order (the hips' action scale is a third of the femur's, so equal action noise explores them a
    third as far in radians); after one update at 1e-4 each std is still within 5 % of its start,
    and a count that is neither one nor the joint count is refused before anything is written."""
    import dataclasses
    import pytest
    import baselines
    from ftsr_bench.train import configs_for, train
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 1, 0)
    ppo_cfg = dataclasses.replace(ppo_cfg, learning_rate=1e-4)
    kw = dict(init_from="checkpoints/walk_pretrain_wheeled_biped.pt", progress=False, log=lambda *a: None)
    per_joint = (0.9, 0.3, 0.3, 0.3, 0.9, 0.3, 0.3, 0.3)
    for reset, want in ((0.3, (0.3,) * 8), (per_joint, per_joint)):
        learner = train(m, task_cfg, ppo_cfg, 1, tmp_path / str(reset), reset_std=reset, **kw)
        std = learner.policy.log_std.exp().detach().numpy()
        assert std == pytest.approx(want, rel=0.05), (reset, std)
    with pytest.raises(ValueError, match="has 2 values; valid: one, or 8"):
        train(m, task_cfg, ppo_cfg, 1, tmp_path / "bad", reset_std=(0.3, 0.9), **kw)
    with pytest.raises(ValueError, match="has 3 values"):   # a list from the API is checked too
        train(m, task_cfg, ppo_cfg, 1, tmp_path / "bad", reset_std=[0.3, 0.9, 0.3], **kw)
    assert not (tmp_path / "bad").exists()


def test_config_json_records_how_the_run_was_made_and_each_resume(tmp_path):
    """config.json holds, beside the task and learner configs, the run's own settings, which no
    config holds: the warm start (path and file SHA-256), its reset std, the budget, the
    evaluation, the checkpoint cadence and every parsed CLI flag. A resume keeps the first start's
    record and adds one entry of its own (a slope continuation's --reset-std was otherwise
    recorded nowhere)."""
    import hashlib
    import json
    from ftsr_bench.cli import main
    warm = "checkpoints/walk_pretrain_wheeled_biped.pt"
    flags = ["train", "--method", "ftsr", "--num-envs", "8", "--no-progress", "--out", str(tmp_path),
             "--set", "ppo.learning_rate=1e-4", "--seed", "3"]
    assert main([*flags, "--iterations", "1", "--init-from", warm, "--set",
                 "run.reset_std=[0.3, 0.9, 0.3, 0.3, 0.9, 0.3, 0.3, 0.3]", "--eval-every", "1",
                 "--set", "run.eval_episodes=4"]) == 0
    config = json.loads((tmp_path / "config.json").read_text())
    run = config["run"]
    assert run["init_from"] == warm and run["init_from_sha256"] == hashlib.sha256(open(warm, "rb").read()).hexdigest()
    assert run["reset_std"] == [0.3, 0.9, 0.3, 0.3, 0.9, 0.3, 0.3, 0.3] and run["iterations"] == 1 and run["seed"] == 3
    assert (run["eval_every"], run["eval_episodes"], run["eval_terrain"]) == (1, 4, "flat")
    assert run["cli"]["num_envs"] == 8 and "ppo.learning_rate=1e-4" in run["cli"]["sets"] and run["cli"]["init_from"] == warm
    assert config["resumes"] == [] and config["task"]["seed"] == 3 and config["ppo"]["learning_rate"] == 1e-4
    assert main([*flags, "--iterations", "2", "--resume"]) == 0
    after = json.loads((tmp_path / "config.json").read_text())
    assert after["run"] == run   # the first start's record, unchanged
    [resume] = after["resumes"]
    assert resume["from_iteration"] == 1 and resume["iterations"] == 2 and resume["cli"]["resume"] is True
    assert resume["init_from"] is None and resume["reset_std"] is None and resume["eval_every"] == 100   # the recipe's


def test_num_steps_sets_the_rollout_length(tmp_path):
    """ppo.num_steps: each iteration collects num_envs x num_steps env steps (progress.csv's
    total_steps), not the default 24 per env."""
    import csv
    from ftsr_bench.cli import main
    assert main(["train", "--method", "no_force", "--num-envs", "4", "--set", "ppo.num_steps=7", "--iterations", "2",
                 "--no-progress", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [int(float(r["total_steps"])) for r in rows] == [28, 56]


def test_fork_branches_a_run_that_resumes_as_the_unforked_one_until_the_change_acts(tmp_path):
    """`ftsr-bench fork`: a kept checkpoint, copied with a setting changed (here a split level
    the help never reaches in two iterations) into a new folder with the run's logs, resumes
    there as the unforked run goes on: the same losses and statistics, to the digit. The fork's
    config.json says what it branched from; bad changes are refused with the key named."""
    import csv
    from ftsr_bench import checkpoint
    from ftsr_bench.cli import main
    from ftsr_bench.fork import fork
    from ftsr_bench.recipe import RecipeError
    a, b = tmp_path / "a", tmp_path / "b"
    flags = ["train", "--method", "ftsr", "--num-envs", "8", "--no-progress", "--set", "task.force.schedule=adaptive",
             "--set", "task.force.adapt_statistic=episode_success", "--seed", "5"]
    assert main([*flags, "--iterations", "1", "--out", str(a)]) == 0
    probe = tmp_path / "probe"
    assert main(["fork", "--checkpoint", str(a / "checkpoint_last.pt"), "--set", "task.assist_split_below=0.05",
                 "--set", "ppo.entropy_coef=0.01", "--out", str(probe)]) == 0
    d, task_cfg, ppo_cfg = checkpoint.load(probe / "checkpoint_last.pt")
    assert task_cfg.assist_split_below == 0.05 and ppo_cfg.entropy_coef == 0.01
    record = json.loads((probe / "config.json").read_text())["fork"]
    assert record["from"] == str(a / "checkpoint_last.pt") and record["iteration"] == 1
    assert record["changes"] == {"task.assist_split_below": 0.05, "ppo.entropy_coef": 0.01}
    # the entropy change acts at once; for the identity the fork changes only the split level
    fork(a / "checkpoint_last.pt", b, ["task.assist_split_below=0.05"])
    for out in (a, b):
        assert main([*flags, "--iterations", "2", "--resume", "--out", str(out)]) == 0
    ra, rb = (list(csv.DictReader(open(out / "progress.csv"))) for out in (a, b))
    assert [r["iteration"] for r in rb] == ["1", "2"]
    assert all(rb[0][k] == v for k, v in ra[0].items())   # the source's row 1, copied (new columns blank)
    same = [k for k in ra[1] if not k.startswith("time/") and k != "steps_per_s"]
    assert len(same) > 20 and all(rb[1][k] == ra[1][k] for k in same), \
        [(k, ra[1][k], rb[1][k]) for k in same if rb[1][k] != ra[1][k]]
    assert float(rb[1]["force_scale/front"]) == float(ra[1]["force/scale"]) > 0.05   # not split
    assert "fork" in json.loads((b / "config.json").read_text())   # kept by the resume
    for bad, says in ((["task.no_such_field=1"], "unknown setting 'task.no_such_field'"),
                      (["task.assist_split_below"], "is not KEY=VALUE"),
                      (["task.assist_split_below=2"], "assist_split_below 2.0 is not valid"),
                      (["run.seed=4"], "is the run's, not the checkpoint's")):
        with pytest.raises(RecipeError, match=says):
            fork(a / "checkpoint_last.pt", tmp_path / "c", bad)
    assert not (tmp_path / "c").exists() and not (tmp_path / "c.fork-tmp").exists()   # nothing written
    with pytest.raises(RecipeError, match="exists; valid: a path that does not exist yet"):
        fork(a / "checkpoint_last.pt", b, ["task.assist_split_below=0.05"])
    # from the shell: one line on stderr, exit code 2
    r = subprocess.run([sys.executable, "-m", "ftsr_bench.cli", "fork", "--checkpoint", str(a / "checkpoint_last.pt"),
                        "--set", "task.no_such_field=1", "--out", str(tmp_path / "c")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "unknown setting" in r.stderr
