"""Faults injected on purpose: kills at moments the test picks, a full disk, tampered and
code-executing checkpoints, simulator blow-ups, non-finite weights, PyBullet workers however
their caller was started and however they die, two writers into one folder.

What is guaranteed (README, "Bad input and faults"; docs/commands.md): nothing already written is lost, every
failure ends with one line that names the path or value and the cause, and a rerun or resume
continues exactly.
"""
import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "ftsr_bench.cli"]
TINY = ["--method", "ftsr", "--num-envs", "8", "--no-progress"]


def cli(*args, timeout=600, **kw):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


def one_line_error(r):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("ftsr-bench: error: "), \
        (r.returncode, r.stderr[-3000:])
    return lines[0]


def policy_of(path):
    from ftsr_bench import checkpoint
    return checkpoint.load(path)[0]["state"]["policy"]


def same_policy(a, b):
    pa, pb = policy_of(a), policy_of(b)
    return pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)


def temporaries(folder):
    return sorted(p.name for p in Path(folder).rglob(".*.tmp*"))


def descendants(pid):
    """Every live process below `pid` (from /proc)."""
    children = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


# -- PyBullet workers ------------------------------------------------------------------------
PLAIN_SCRIPT = textwrap.dedent("""\
    import numpy as np
    import backends, robots
    import ftsr_bench
    spec = robots.get("wheeled_biped")
    be = backends.make("pybullet", spec, "slope", 6)
    be.step(np.tile(spec.arr("default_joint_pos"), (6, 1)), np.zeros((6, 2)))
    print("backend", be.state().base_pos.shape)
    be.close()
    env = ftsr_bench.make_env(backend="pybullet", terrain="mixed", num_envs=4)
    obs, _ = env.reset(seed=0)
    print("env", obs.shape)
    env.close()
""")


@pytest.mark.parametrize("how", ["file", "stdin", "dash_c"])
def test_pybullet_works_from_a_script_without_a_main_guard(tmp_path, how):
    """The workers are programs of their own: a script without `if __name__ == "__main__":`,
    a script on stdin and `python -c` work (spawned workers re-ran the caller's main module and
    failed with "could not load ... wheeled_biped.urdf", or hung)."""
    script = tmp_path / "first.py"
    script.write_text(PLAIN_SCRIPT)
    args = {"file": ([sys.executable, str(script)], None), "stdin": ([sys.executable, "-"], PLAIN_SCRIPT),
            "dash_c": ([sys.executable, "-c", PLAIN_SCRIPT], None)}[how]
    r = subprocess.run(args[0], input=args[1], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "backend (6, 3)" in r.stdout and "env (4, 31)" in r.stdout, r.stdout


def test_a_dead_pybullet_worker_says_how_it_died_and_the_others_are_closed(biped):
    import backends
    from backends.pybullet import WorkerDied
    be = backends.make("pybullet", biped, "flat", 4, num_workers=2)
    procs = [w.proc for w in be.workers]
    os.kill(procs[0].pid, signal.SIGKILL)
    procs[0].wait(timeout=10)
    with pytest.raises(WorkerDied, match="PyBullet worker 0 was killed by SIGKILL"):
        be.step(np.tile(biped.arr("default_joint_pos"), (4, 1)), np.zeros((4, 2)))
    assert procs[1].wait(timeout=10) == 0 and be.workers == []


def test_a_worker_that_fails_at_start_reports_its_own_error(biped, tmp_path):
    """A worker that cannot start (here: the package it runs cannot be imported) names its own
    error, not a URDF problem."""
    import backends
    from backends.pybullet import WorkerDied, _Worker
    old = _Worker.CODE
    _Worker.CODE = "raise SystemExit('no world for you')"
    try:
        with pytest.raises(WorkerDied, match="PyBullet worker 0 exited with code 1: no world for you"):
            backends.make("pybullet", biped, "flat", 2, num_workers=2)
    finally:
        _Worker.CODE = old


def test_pybullet_workers_end_with_their_parent(tmp_path):
    """A SIGKILLed parent leaves no PyBullet worker behind."""
    code = ("import time, backends, robots\n"
            "be = backends.make('pybullet', robots.get('wheeled_biped'), 'flat', 4, num_workers=2)\n"
            "print('ready', flush=True)\ntime.sleep(600)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        workers = descendants(p.pid)
        assert len(workers) == 2
        p.kill()
        p.wait()
        deadline = time.time() + 10
        while any(alive(w) for w in workers) and time.time() < deadline:
            time.sleep(0.2)
        assert not any(alive(w) for w in workers)
    finally:
        p.kill()


# -- devices and locks ------------------------------------------------------------------------
def test_cuda_without_cuda_is_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from ftsr_bench import cli as cli_mod
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    out = tmp_path / "run"
    rc = cli_mod.main(["train", "--device", "cuda", "--iterations", "1", "--out", str(out), *TINY])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "device 'cuda' is not available" in err[0] and "valid: cpu" in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("cmd", ["train", "compare"])
def test_a_second_writer_into_a_folder_in_use_is_refused(tmp_path, cmd):
    """A folder another run is writing (its lock held here, as that run holds it) is refused
    with one line naming the holder; nothing in the folder changes."""
    from ftsr_bench.folder_lock import folder_lock
    out = tmp_path / "run"
    with folder_lock(out, "ftsr-bench train --out run (the first run)"):
        (out / "progress.csv").write_text("iteration\n1\n")
        args = (["train", "--iterations", "1", *TINY] if cmd == "train" else
                ["compare", "--methods", "no_force", "--terrains", "flat", "--iterations", "1", "--num-envs", "8"])
        line = one_line_error(cli(*args, "--out", out))
        assert f"{out} is in use by pid {os.getpid()} (ftsr-bench train --out run (the first run), started" in line
        assert sorted(p.name for p in out.iterdir()) == [".lock", "progress.csv"]
        assert (out / "progress.csv").read_text() == "iteration\n1\n"
    # released with its holder: the folder is usable again
    r = cli("train", "--iterations", "1", *TINY, "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]


def test_the_lock_is_released_when_its_holder_is_killed(tmp_path):
    out = tmp_path / "run"
    code = (f"import time; from ftsr_bench.folder_lock import folder_lock\n"
            f"with folder_lock({str(out)!r}, 'holder'):\n    print('held', flush=True); time.sleep(600)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    from ftsr_bench.folder_lock import FolderInUse, folder_lock
    with pytest.raises(FolderInUse, match=f"in use by pid {p.pid} \\(holder"):
        with folder_lock(out, "second"):
            pass
    p.kill()
    p.wait()
    with folder_lock(out, "third"):
        pass


# -- kills during training --------------------------------------------------------------------
@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """An unkilled run: 6 iterations, a checkpoint every 2, kept every 4."""
    out = tmp_path_factory.mktemp("reference")
    r = cli("train", *TINY, "--iterations", "6", "--set", "run.checkpoint_every=2", "--set", "run.keep_every=4", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


KILL_IN_WRITE = textwrap.dedent("""\
    import os, signal, sys
    from pathlib import Path
    import ftsr_bench.checkpoint as ck
    from ftsr_bench.atomic import temporary_name
    target, nth = sys.argv[1].split("@")
    real, seen = ck.write_bytes, []
    def write_then_die(path, data):
        seen.append(Path(path).name)
        if seen.count(target) == int(nth) and Path(path).name == target:   # half the file, then a kill
            with open(temporary_name(Path(path)), "wb") as f:
                f.write(data[: len(data) // 2])
            os.kill(os.getpid(), signal.SIGKILL)
        return real(path, data)
    ck.write_bytes = write_then_die
    from ftsr_bench.cli import main
    sys.exit(main(sys.argv[2:]))
""")


@pytest.mark.parametrize("target", ["checkpoint_00004.pt@1", "checkpoint_last.pt@2"])
def test_a_kill_during_a_checkpoint_write_loses_nothing(tmp_path, reference_run, target):
    """SIGKILL halfway through writing the kept checkpoint of iteration 4 (or `last` after it):
    the last checkpoint on disk still loads, the resume writes the kept file after all, the
    half-written temporary is removed, and the run ends with the unkilled run's weights."""
    out = tmp_path / "run"
    args = ["train", *TINY, "--iterations", "6", "--set", "run.checkpoint_every=2", "--set", "run.keep_every=4", "--out", str(out)]
    r = subprocess.run([sys.executable, "-c", KILL_IN_WRITE, target, *args], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == -signal.SIGKILL, r.stderr[-2000:]
    assert temporaries(out), "the kill left no half-written file: the fault was not injected"
    from ftsr_bench import checkpoint
    assert checkpoint.load(out / "checkpoint_last.pt")[0]["state"]["iteration"] == 2
    r = cli(*args, "--resume")
    assert r.returncode == 0, r.stderr[-2000:]
    assert temporaries(out) == []
    for name in ("checkpoint_00004.pt", "checkpoint_00006.pt", "checkpoint_last.pt"):
        assert same_policy(out / name, reference_run / name), name


def test_a_kill_at_a_random_moment_of_training_loses_nothing(tmp_path, reference_run):
    """SIGKILL at moments drawn here (printed on failure); each resume continues to the unkilled
    run's weights and log."""
    rng = random.Random(int(time.time()))
    out = tmp_path / "run"
    args = ["train", *TINY, "--iterations", "6", "--set", "run.checkpoint_every=2", "--set", "run.keep_every=4", "--out", str(out)]
    moments = []
    for _ in range(2):
        p = subprocess.Popen([*CLI, *args, "--resume"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while not (out / "progress.csv").exists() and p.poll() is None:
            time.sleep(0.05)
        moments.append(round(rng.uniform(0.0, 2.5), 2))
        time.sleep(moments[-1])
        p.kill()
        p.wait()
    r = cli(*args, "--resume")
    assert r.returncode == 0, (moments, r.stderr[-2000:])
    assert same_policy(out / "checkpoint_last.pt", reference_run / "checkpoint_last.pt"), moments
    iters = [row.split(",")[0] for row in (out / "progress.csv").read_text().splitlines()[1:]]
    assert iters == [str(i) for i in range(1, 7)], (moments, iters)
    assert temporaries(out) == [], moments


def test_a_sigkilled_compare_leaves_no_worker_and_its_rerun_completes(tmp_path):
    out = tmp_path / "cmp"
    args = ["compare", "--methods", "ftsr,no_force", "--terrains", "flat", "--backends", "mujoco",
            "--iterations", "40", "--num-envs", "8", "--episodes", "4", "--out", str(out)]
    p = subprocess.Popen([*CLI, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cells = [out / "cells" / f"{m}__mujoco__s0" for m in ("ftsr", "no_force")]
    deadline = time.time() + 300
    while not all((c / "checkpoint_last.pt").exists() for c in cells) and time.time() < deadline:
        time.sleep(0.2)
    assert p.poll() is None, "compare ended before it could be killed"
    workers = descendants(p.pid)
    assert len(workers) >= 2
    p.kill()
    p.wait()
    deadline = time.time() + 15
    while any(alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(alive(w) for w in workers), "compare's workers outlived it"
    r = cli(*args)
    assert r.returncode == 0, r.stderr[-2000:]
    for c in cells:
        iters = [row.split(",")[0] for row in (c / "progress.csv").read_text().splitlines()[1:]]
        assert iters == [str(i) for i in range(1, 41)], (c.name, iters)
        assert json.loads((c / "result.json").read_text())["budget"]["iterations"] == 40


def test_a_cell_resumed_at_another_budget_is_refused_and_results_carry_the_trained_budget(tmp_path):
    import baselines
    from ftsr_bench.compare import run_cell
    from ftsr_bench.train import configs_for, train
    out = tmp_path / "cmp"
    cell_dir = out / "cells" / "no_force__mujoco__s0"
    m = baselines.get("no_force")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 1, 0)
    train(m, task_cfg, ppo_cfg, 1, cell_dir, progress=False, log=lambda *a: None)
    line = one_line_error(cli("compare", "--methods", "no_force", "--terrains", "flat", "--backends", "mujoco",
                              "--iterations", "1", "--num-envs", "16", "--episodes", "4", "--out", out))
    assert line.endswith("started training with num_envs 8 (asked 16); valid: the same --num-envs, or another --out")
    res = run_cell({"method": "no_force", "backend": "mujoco", "seed": 0, "iterations": 1, "num_envs": 16,
                    "episodes": 2, "eval_seed": 777, "robot": "wheeled_biped", "dir": str(cell_dir), "sets": [],
                    "terrains": ["flat"], "eval_backends": ["mujoco"]})
    assert res["budget"]["num_envs"] == 8 and res["budget"]["iterations"] == 1


# -- a full disk ------------------------------------------------------------------------------
def _can_mount():
    if os.geteuid() != 0:
        return False
    probe = Path(f"/tmp/ftsr-mount-probe-{os.getpid()}")
    probe.mkdir(exist_ok=True)
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(probe)],
                        capture_output=True).returncode == 0
    if ok:
        subprocess.run(["umount", str(probe)], check=True)
    probe.rmdir()
    return ok


@pytest.fixture
def disk(tmp_path):
    """A folder on a small disk, and `fill()` to use up its free space. Root: a tmpfs of 32 MB
    mounted there; otherwise the file-size limit of the commands run by `run` (RLIMIT_FSIZE:
    a write past it fails with EFBIG as a full disk fails with ENOSPC)."""
    import resource
    folder = tmp_path / "disk"
    folder.mkdir()
    mounted = _can_mount()
    if mounted:
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=32m", "tmpfs", str(folder)], check=True)
    state = {"full": False}

    class Disk:
        path = folder

        @staticmethod
        def fill():
            if mounted:
                with open(folder / "filler", "wb", buffering=0) as f:
                    for block in (65536, 512):   # then the last partial block too
                        try:
                            while True:
                                f.write(b"\0" * block)
                        except OSError:
                            pass
            state["full"] = True

        @staticmethod
        def run(*args):
            def limit():
                if state["full"] and not mounted:
                    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
                    resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
            return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=600,
                                  preexec_fn=limit)
    yield Disk
    if mounted:
        subprocess.run(["umount", "-l", str(folder)], check=False)


FULL = ("No space left on device", "File too large")


def test_render_onto_a_full_disk_fails_and_keeps_the_old_video(disk):
    video = disk.path / "v.webm"
    r = disk.run("render", "--backend", "mujoco", "--seconds", "1", "--out", video)
    assert r.returncode == 0, r.stderr[-2000:]
    before = video.read_bytes()
    disk.fill()
    line = one_line_error(disk.run("render", "--backend", "mujoco", "--seconds", "1", "--seed", "3", "--out", video))
    assert f"could not write {video}" in line and any(c in line or "frames" in line for c in FULL), line
    assert video.read_bytes() == before and temporaries(disk.path) == []


def test_training_onto_a_full_disk_fails_in_one_line_and_keeps_the_last_checkpoint(disk):
    out = disk.path / "run"
    args = ["train", *TINY, "--set", "run.checkpoint_every=1", "--out", out]
    r = disk.run(*args, "--iterations", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    disk.fill()
    line = one_line_error(disk.run(*args, "--iterations", "3", "--resume"))
    assert "could not write " + str(out) in line and any(c in line for c in FULL), line
    from ftsr_bench import checkpoint
    assert checkpoint.load(out / "checkpoint_last.pt")[0]["state"]["iteration"] == 1
    assert temporaries(out) == []


@pytest.mark.parametrize("fmt,suffix", [("torchscript", "pt"), ("onnx", "onnx")])
def test_export_onto_a_full_disk_fails_in_one_line(disk, fmt, suffix):
    disk.fill()
    target = disk.path / f"policy.{suffix}"
    line = one_line_error(disk.run("export", "--checkpoint", ROOT / "checkpoints" / "ftsr_wheeled_biped.pt",
                                   "--format", fmt, "--out", target))
    assert f"could not write {target}" in line and any(c in line for c in FULL), line
    assert not target.exists() and temporaries(disk.path) == []


# -- checkpoints ------------------------------------------------------------------------------
def test_a_checkpoint_with_one_changed_byte_is_refused(tmp_path):
    from ftsr_bench import checkpoint
    data = bytearray((ROOT / "checkpoints" / "ftsr_wheeled_biped.pt").read_bytes())
    data[len(data) // 2] ^= 0x01
    bad = tmp_path / "bad.pt"
    bad.write_bytes(bytes(data))
    with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
        checkpoint.load(bad)


def test_a_code_executing_pickle_is_refused_and_nothing_runs(tmp_path):
    from ftsr_bench import checkpoint
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))
    path = tmp_path / "evil.pt"
    torch.save({"format": checkpoint.FORMAT, "payload": Evil()}, path)
    with pytest.raises(checkpoint.CheckpointError, match="is corrupt or not an ftsr-bench checkpoint"):
        checkpoint.load(path)
    assert not marker.exists()


def _state_with_nan():
    from ftsr_bench import checkpoint
    d, task_cfg, ppo_cfg = checkpoint.load(ROOT / "checkpoints" / "ftsr_wheeled_biped.pt")
    policy = {k: v.clone() for k, v in d["state"]["policy"].items()}
    name = next(k for k, v in policy.items() if v.is_floating_point())
    policy[name].view(-1)[0] = float("nan")
    return d, task_cfg, ppo_cfg, {**d["state"], "policy": policy}, name


def test_non_finite_weights_are_not_saved(tmp_path):
    from ftsr_bench import checkpoint
    d, task_cfg, ppo_cfg, state, name = _state_with_nan()
    path = tmp_path / "nan.pt"
    with pytest.raises(checkpoint.CheckpointError, match=f"weights are not finite in 1 tensor\\(s\\) \\({name}\\)"):
        checkpoint.save(path, d["method"], task_cfg, ppo_cfg, state)
    assert not path.exists() and temporaries(tmp_path) == []


def test_a_checkpoint_with_non_finite_weights_is_refused_as_such(tmp_path, monkeypatch):
    from ftsr_bench import checkpoint
    d, task_cfg, ppo_cfg, state, name = _state_with_nan()
    path = tmp_path / "nan.pt"
    with monkeypatch.context() as m:   # written as an older or foreign writer would
        m.setattr(checkpoint, "non_finite_tensors", lambda tensors: [])
        checkpoint.save(path, d["method"], task_cfg, ppo_cfg, state)
    r = cli("eval", "--checkpoint", path, "--episodes", "4")
    line = one_line_error(r)
    assert f"has non-finite policy weights in 1 tensor(s) ({name})" in line, line


# -- simulator blow-ups -----------------------------------------------------------------------
BLOWN = (0, 1, 2, 3)


@pytest.fixture
def blow_up(monkeypatch):
    """The MuJoCo backend's state turns non-finite for envs 0-3 at its 40th read."""
    from backends.mujoco import MujocoBackend
    real = MujocoBackend.state
    calls = {"n": 0}

    def state(self):
        s = real(self)
        calls["n"] += 1
        if calls["n"] == 40:
            s.base_pos[list(BLOWN)] = np.nan
            s.joint_vel[list(BLOWN)] = np.inf
        return s
    monkeypatch.setattr(MujocoBackend, "state", state)
    return calls


def test_a_blow_up_in_evaluation_is_reset_counted_and_a_failure(blow_up):
    from ftsr_bench.evaluate import evaluate_checkpoint
    res = evaluate_checkpoint(ROOT / "checkpoints" / "ftsr_wheeled_biped.pt", "mujoco", "flat", 8, seed=5,
                              num_envs=8)
    assert blow_up["n"] > 40
    assert res["sim_failures"] == 4 and res["episodes_with_sim_failure"] == 4
    assert res["success_rate"] <= 50.0


def test_a_blow_up_in_training_is_reset_counted_and_logged(tmp_path, blow_up):
    import csv

    import baselines
    from ftsr_bench.train import configs_for, train
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 3, 0)
    learner = train(m, task_cfg, ppo_cfg, 3, tmp_path, progress=False, log=lambda *a: None)
    assert learner.iteration == 3
    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert [float(r["sim_failures"]) for r in rows][-1] == 4.0


def test_a_resume_that_fails_on_its_logs_records_no_resume(tmp_path):
    """A resume that cannot read its run's log stops before config.json gains a "resumes" entry."""
    out = tmp_path / "run"
    r = cli("train", *TINY, "--iterations", "1", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    config = (out / "config.json").read_text()
    (out / "progress.csv").write_text("iteration,x\n1,2\niteration,x\n")   # two writers' rows
    one_line_error(cli("train", *TINY, "--iterations", "2", "--resume", "--out", out))
    assert (out / "config.json").read_text() == config


def test_robots_in_different_worlds_of_one_worker_move_alike(biped):
    """A worker splits its robots over worlds of ROBOTS_PER_WORLD (the cost per robot of one
    world grows with its robots): robots in its first and last world, reset alike, stay alike."""
    import backends
    from conftest import lying_pose
    n = 7
    be = backends.make("pybullet", biped, "flat", n, num_workers=1, robots_per_world=3)
    try:
        pos, quat, q = lying_pose(biped, n)
        be.reset(np.arange(n), pos, quat, q)
        for _ in range(50):
            be.step(q, np.zeros((n, 2)))
        st = be.state()
        assert be.worlds_per_worker == [3]
        assert np.abs(st.base_pos - st.base_pos[0]).max() < 1e-9 and np.abs(st.joint_pos - st.joint_pos[0]).max() < 1e-9
    finally:
        be.close()
