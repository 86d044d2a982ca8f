"""Every command in the README runs as written, at a tiny budget: the budget flags are shrunk
(episodes, iterations, envs, video length) and the outputs go to a temporary folder; nothing
else about a command changes. `make demo` runs as `ftsr-bench demo --quick` (what it calls)."""
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```(\w*)\n(.*?)```", README, re.S)
COMMANDS = [line.split("  #")[0].strip() for lang, body in BLOCKS if not lang for line in body.splitlines()
            if line.startswith(("ftsr-bench ", "make "))]
PYTHON = [body for lang, body in BLOCKS if lang == "python"]
# flag -> the tiny value it takes here (a flag the command lacks is added only where listed)
TINY = {"--episodes": "4", "--iterations": "1", "--seeds": "1", "--num-envs": "8", "--seconds": "0.5",
        "--eval-every": "0", "--steps": "10"}
ADD = {"eval": [("--num-envs", "4")],
       # a compare recipe's own table (configs/paper_table.toml: nine methods, three seeds, three terrains)
       # is cut to two of its methods, one seed and one terrain here
       "compare": [("--num-envs", "8"), ("--episodes", "4"), ("--iterations", "1"), ("--seeds", "1"),
                   ("--methods", "ftsr,host"), ("--terrains", "flat")],
       "render": [("--seconds", "0.5"), ("--width", "64"), ("--height", "64")],
       "train": [("--num-envs", "8"), ("--iterations", "1"), ("--no-progress", None)],
       "bench-sim": [("--steps", "10")]}


def test_the_readme_is_a_short_guide():
    assert len(README.encode()) <= 15_000
    assert len(COMMANDS) >= 10 and len(PYTHON) == 1


def tiny(command: str, tmp: Path) -> list[str]:
    words = command.split()
    if words[:2] == ["make", "demo"]:
        return ["demo", "--quick", "--out", str(tmp / "demo")]
    assert words[0] == "ftsr-bench", command
    args, out = words[1:], []
    i = 0
    while i < len(args):
        a = args[i]
        if a in TINY and i + 1 < len(args):
            out += [a, TINY[a]]
            i += 2
            continue
        if a in ("--out", "--json") and i + 1 < len(args):
            out += [a, str(tmp / Path(args[i + 1]).name)]
            i += 2
            continue
        out.append(a)
        i += 1
    for flag, value in ADD.get(args[0], []):
        if flag not in out:
            out += [flag] + ([value] if value is not None else [])
    return out


@pytest.mark.parametrize("command", [c for c in COMMANDS if not c.startswith("make test")])
def test_each_readme_command_runs(command, tmp_path):
    args = tiny(command, tmp_path)
    r = subprocess.run([sys.executable, "-m", "ftsr_bench.cli", *args], capture_output=True, text=True,
                       timeout=600, cwd=ROOT)
    assert r.returncode == 0, (args, r.stderr[-2000:])
    if args[0] == "demo":   # what the README says the demo writes
        report = (tmp_path / "demo" / "report.md").read_text()
        for name in ("recovery_back_mujoco.webm", "recovery_strip.png", "success_per_pose.png", "results.json"):
            assert (tmp_path / "demo" / name).stat().st_size > 0, name
        assert "ftsr_one_command_slope_s12.pt" in report and "](recovery_strip.png)" in report


def test_the_readme_python_example_runs(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(PYTHON[0].replace("range(500)", "range(50)"))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]


def test_method_md_names_code_that_exists():
    """Every `ftsr_bench.…` name docs/method.md cites resolves to a module attribute."""
    import importlib
    text = (ROOT / "docs" / "method.md").read_text()
    names = sorted(set(re.findall(r"`(ftsr_bench(?:\.\w+)+)`", text)))
    assert len(names) >= 12
    for name in names:
        parts = name.split(".")
        for cut in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:cut]))
                break
            except ImportError:
                continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)   # AttributeError names a stale citation
    for eq in range(1, 11):
        assert f"| Eq. {eq} |" in text, eq
    for table in ("I", "II", "III", "IV", "V"):
        assert f"| Table {table} |" in text, table
