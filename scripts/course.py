"""A run's course, and several runs' side by side: the help level, per-pose success in training
and in the protocol, and the milestones where seeds part (each pose's first unassisted rise, the
help at 0, the first evaluation at >= 90 %).

    python scripts/course.py runs/d21 runs/d22 [--every 100] [--csv OUT]

Reads each run's progress.csv (training statistics, every iteration) and eval.csv (the protocol
every run.eval_every iterations); either may be missing (docs/notebook/run_records keep eval.csv
and the compact course.csv this script writes with --csv).
"""
from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

POSES = ("front", "back", "left", "right")
# the training columns kept per row: the help, and per pose the help, the pose curriculum's
# smoothed success, the assisted episodes' success (blank in runs from before it was logged) and
# the unassisted (dropout) success
COLUMNS = ("force/scale", *(f"force_scale/{p}" for p in POSES), *(f"pose_success/{p}" for p in POSES),
           *(f"assisted_success/{p}" for p in POSES), "unassisted_episode_success",
           *(f"unassisted_success/{p}" for p in POSES), "stage", "time/train_total_s")


def _read(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def milestones(progress: list[dict], evals: list[dict]) -> dict:
    """{name: iteration or None}: each pose's first unassisted rise in training (a dropout
    episode of that pose that succeeded) and in the protocol (> 0 % of the pose), the first
    iteration with no help, and the first evaluation at >= 90 %."""
    out = {}
    for p in POSES:
        out[f"first_unassisted_rise/{p}"] = next(
            (int(_num(r["iteration"])) for r in progress if _num(r.get(f"unassisted_success/{p}")) > 0), None)
        out[f"first_protocol_rise/{p}"] = next(
            (int(_num(r["iteration"])) for r in evals if _num(r.get(p)) > 0), None)
    out["help_off"] = next((int(_num(r["iteration"])) for r in progress if _num(r.get("force/scale")) == 0.0), None)
    out["first_eval_90"] = next((int(_num(r["iteration"])) for r in evals if _num(r.get("success_rate")) >= 90.0),
                                None)
    return out


def course(run: Path, every: int) -> list[dict]:
    """One row every `every` iterations: the mean of COLUMNS over the iterations since the row
    before, and the evaluation at that iteration where there is one."""
    progress, evals = _read(run / "progress.csv"), _read(run / "eval.csv")
    by_it = {int(_num(r["iteration"])): r for r in evals}
    last = max([int(_num(r["iteration"])) for r in progress] + list(by_it) + [0])
    rows = []
    for end in range(every, last + 1, every):
        block = [r for r in progress if end - every < int(_num(r["iteration"])) <= end]
        row = {"iteration": end}
        for c in COLUMNS:
            vals = [_num(r.get(c)) for r in block]
            vals = [v for v in vals if not math.isnan(v)]
            row[c] = round(sum(vals) / len(vals), 3) if vals else ""
        e = by_it.get(end, {})
        row["eval"] = e.get("success_rate", "")
        row.update({f"eval/{p}": e.get(p, "") for p in POSES})
        rows.append(row)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--every", type=int, default=100)
    ap.add_argument("--csv", type=Path, default=None, help="write the first run's course here")
    args = ap.parse_args(argv)
    for run in args.runs:
        if not (run / "progress.csv").is_file() and not (run / "eval.csv").is_file():
            ap.error(f"run {str(run)!r} has neither progress.csv nor eval.csv; valid: a run folder")
    short = {"force/scale": "s", **{f"force_scale/{p}": f"s_{p[0]}" for p in POSES},
             **{f"unassisted_success/{p}": f"u_{p[0]}" for p in POSES}, "eval": "eval"}
    for run in args.runs:
        rows = course(run, args.every)
        print(f"\n{run}")
        print("  iteration " + " ".join(f"{v:>6}" for v in short.values()))
        for r in rows:
            print(f"  {r['iteration']:>9} " + " ".join(f"{str(r[k])[:6]:>6}" for k in short))
        m = milestones(_read(run / "progress.csv"), _read(run / "eval.csv"))
        print("  " + ", ".join(f"{k} {v}" for k, v in m.items()))
    if args.csv:
        rows = course(args.runs[0], args.every)
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
