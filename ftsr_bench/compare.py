"""`ftsr-bench compare`: methods x backends x terrains x seeds at one budget.

A cell trains one method on one backend and terrain with one seed, then evaluates it (no
assist) on that terrain on both backends: the same-backend result feeds the ablation table,
the other backend's the sim-to-sim block. Cells run in parallel processes up to the core
count; a finished cell leaves `cells/<name>/result.json` (written atomically) and is skipped
on re-run, so a killed run loses at most the cells in flight (which resume from their last
checkpoint). One compare at a time writes a folder (`folder_lock`), and its workers end with it
(`backends.lifeline`): a killed compare leaves no cell training for nobody. A cell's result
carries the budget it was trained with, read from its checkpoint. Writes results.md,
results.csv, results.json and the training plots."""
from __future__ import annotations

import csv
import itertools
import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from . import atomic


def _worker_init(parent_pid: int):
    from backends.lifeline import exit_with_parent
    exit_with_parent(parent_pid)


def run_cell(cell: dict) -> dict:
    """Train + evaluate one cell (runs in a worker process)."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch
    torch.set_num_threads(1)
    import baselines
    from .evaluate import evaluate_checkpoint
    from .recipe import resolve
    from .train import train
    out = Path(cell["dir"])
    done = out / "result.json"
    if done.exists():
        return json.loads(done.read_text())
    m = baselines.get(cell["method"])
    # the method's recipe (its warm start and stages included) at this cell's budget
    r = resolve(method=cell["method"], robot=cell["robot"], backend=cell["backend"], terrain=cell["terrain"],
                num_envs=cell["num_envs"], iterations=cell["iterations"], seed=cell["seed"])
    train(m, r.task, r.ppo, cell["iterations"], out, cell["seed"], resume=True, init_from=r.run.init_from,
          reset_std=r.run.reset_std, checkpoint_every=max(1, min(25, cell["iterations"])), keep_every=10 ** 9,
          progress=False, log=lambda *a: None, stages=r.run.stages)
    ckpt = out / "checkpoint_last.pt"
    from .checkpoint import load
    d, trained, _ = load(ckpt)   # the budget it was trained with (a resume keeps the saved one)
    evals = {b: evaluate_checkpoint(ckpt, b, cell["terrain"], cell["episodes"], seed=10_000 + cell["seed"],
                                    num_envs=min(cell["episodes"], 64))
             for b in cell["eval_backends"]}
    res = {**{k: cell[k] for k in ("method", "backend", "terrain", "seed")},
           "iterations": int(d["state"]["iteration"]), "num_envs": trained.num_envs, "eval": evals}
    atomic.write_json(done, res)
    return res


def _mean_std(vals):
    vals = [v for v in vals if v is not None]
    if not vals:
        return None, None
    return float(np.mean(vals)), float(np.std(vals))


def _fmt(ms, digits=2):
    m, s = ms
    return "/" if m is None else f"{m:.{digits}f} ± {s:.{digits}f}"


def summarize(results, methods, backends, terrains):
    rows = []
    for method, backend, terrain in itertools.product(methods, backends, terrains):
        cells = [r for r in results if r["method"] == method and r["backend"] == backend and r["terrain"] == terrain]
        if not cells:
            continue
        for eval_backend in sorted({b for c in cells for b in c["eval"]}):
            ev = [c["eval"][eval_backend] for c in cells if eval_backend in c["eval"]]
            row = {"method": method, "train_backend": backend, "eval_backend": eval_backend, "terrain": terrain,
                   "seeds": len(ev)}
            for k in ("success_rate", "e_feet", "e_smth", "e_engy"):
                row[k], row[k + "_std"] = _mean_std([e[k] for e in ev])
            rows.append(row)
    return rows


def write_tables(out: Path, rows, terrains):
    fields = ["method", "train_backend", "eval_backend", "terrain", "seeds", "success_rate", "success_rate_std",
              "e_feet", "e_feet_std", "e_smth", "e_smth_std", "e_engy", "e_engy_std"]
    with atomic.replacing(out / "results.csv") as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            for r in rows:
                w.writerow(r)
    atomic.write_json(out / "results.json", rows)
    md = ["# Comparison", "", "Mean ± std over seeds; success in %, E_* over successful episodes ('/' if none).",
          "", "## Ablation table (trained and evaluated on the same backend)", ""]
    head = "| method | backend | " + " | ".join(f"{t}: E_succ | E_feet | E_smth | E_engy" for t in terrains) + " | seeds |"
    md += [head, "|" + "---|" * (3 + 4 * len(terrains))]
    keys = sorted({(r["method"], r["train_backend"]) for r in rows}, key=lambda k: (k[0], k[1]))
    for method, backend in keys:
        cells = []
        seeds = 0
        for t in terrains:
            r = next((r for r in rows if r["method"] == method and r["train_backend"] == backend
                      and r["eval_backend"] == backend and r["terrain"] == t), None)
            if r is None:
                cells += ["-"] * 4
                continue
            seeds = r["seeds"]
            cells += [_fmt((r["success_rate"], r["success_rate_std"]), 1)] + \
                [_fmt((r[k], r[k + "_std"])) for k in ("e_feet", "e_smth", "e_engy")]
        md.append(f"| {method} | {backend} | " + " | ".join(cells) + f" | {seeds} |")
    md += ["", "## Sim-to-sim (trained on one backend, evaluated on the other)", "",
           "| method | trained on | evaluated on | terrain | success % | E_feet | E_smth | E_engy |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["train_backend"] != r["eval_backend"]:
            md.append(f"| {r['method']} | {r['train_backend']} | {r['eval_backend']} | {r['terrain']} | "
                      f"{_fmt((r['success_rate'], r['success_rate_std']), 1)} | "
                      + " | ".join(_fmt((r[k], r[k + '_std'])) for k in ("e_feet", "e_smth", "e_engy")) + " |")
    atomic.write_text(out / "results.md", "\n".join(md) + "\n")


def plot_training(out: Path, run_dirs: dict):
    """The paper's two training figures, per method: assist force and height reward against
    iteration; success (proxy) and feet distance against iteration."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    series = {}
    for label, d in run_dirs.items():
        p = Path(d) / "progress.csv"
        if not p.exists():
            continue
        with open(p) as f:
            rows = list(csv.DictReader(f))
        if rows:
            series[label] = {k: np.array([float(r.get(k) or 0.0) for r in rows])
                             for k in ("iteration", "force/mean_N", "reward/base_height", "success_proxy",
                                       "reward/feet_distance")}
    paths = []
    for name, (k1, t1), (k2, t2) in (
            ("training_force_height.png", ("force/mean_N", "mean assist force (N)"),
             ("reward/base_height", "base-height reward per step")),
            ("training_success_feet.png", ("success_proxy", "fraction of env-steps above h_succ"),
             ("reward/feet_distance", "feet-distance reward per step"))):
        fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
        for label, s in series.items():
            ax[0].plot(s["iteration"], s[k1], label=label)
            ax[1].plot(s["iteration"], s[k2], label=label)
        ax[0].set_ylabel(t1)
        ax[1].set_ylabel(t2)
        for a in ax:
            a.set_xlabel("iteration")
            a.grid(alpha=0.3)
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        with atomic.replacing(out / name) as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        paths.append(out / name)
    return paths


def _parse_list(text, valid, what):
    items = [x.strip() for x in text.split(",") if x.strip()]
    for x in items:
        if x not in valid:
            raise ValueError(f"unknown {what} {x!r}; valid choices: {', '.join(valid)}")
    if not items:
        raise ValueError(f"no {what} given; valid choices: {', '.join(valid)}")
    dup = next((x for i, x in enumerate(items) if x in items[:i]), None)
    if dup is not None:   # two cells of one name would train in one directory at once
        raise ValueError(f"{what} {dup!r} given twice in {text!r}; valid: distinct names")
    return items


def compare(args) -> int:
    import baselines
    from backends import BACKENDS
    from robots import TASK_BACKENDS
    from backends.terrain import TERRAIN_NAMES
    methods = _parse_list(args.methods, tuple(baselines.METHODS), "method")
    robot = getattr(args, "robot", "wheeled_biped")
    backends_ = _parse_list(args.backends, BACKENDS, "backend")
    task_backends = TASK_BACKENDS.get(robot, BACKENDS)   # an unknown robot is named by the cells' config
    wrong = next((b for b in backends_ if b not in task_backends), None)
    if wrong is not None:
        raise ValueError(f"backend {wrong!r} is not valid for robot {robot!r}; valid choices: {', '.join(task_backends)}")
    terrains = _parse_list(args.terrains, TERRAIN_NAMES, "terrain")
    executor = getattr(args, "executor", "local")
    if getattr(args, "address", None) is not None and executor != "ray":
        raise ValueError(f"address {args.address!r} is for a Ray cluster; valid: --address with --executor ray")
    out = Path(args.out)
    from .folder_lock import folder_lock, holder_command
    with folder_lock(out, holder_command()):
        return _compare(args, out, methods, robot, backends_, task_backends, terrains, executor)


def _started_budget(cell_dir: Path):
    """num_envs of a cell that has started training (its config.json), else None."""
    try:
        return json.loads((cell_dir / "config.json").read_text())["task"]["num_envs"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _compare(args, out, methods, robot, backends_, task_backends, terrains, executor):
    (out / "cells").mkdir(parents=True, exist_ok=True)
    cells = []
    for method, backend, terrain, seed in itertools.product(methods, backends_, terrains, range(args.seeds)):
        name = f"{method}__{backend}__{terrain}__s{seed}"
        cells.append({"method": method, "backend": backend, "terrain": terrain, "seed": seed,
                      "iterations": args.iterations, "num_envs": args.num_envs, "episodes": args.episodes,
                      "robot": robot, "dir": str(out / "cells" / name),
                      "eval_backends": list(dict.fromkeys([backend] + list(task_backends)))})
    todo, results = [], []
    for c in cells:
        result = Path(c["dir"]) / "result.json"
        if not result.exists():
            started = _started_budget(Path(c["dir"]))
            if started is not None and started != c["num_envs"]:   # its resume would keep the saved one
                raise ValueError(f"cell {Path(c['dir']).name} in {out} started training with num_envs {started} "
                                 f"(asked {c['num_envs']}); valid: the same --num-envs, or another --out")
            todo.append(c)
            continue
        done = json.loads(result.read_text())
        # a finished cell is reused only at this call's budget, not silently at another
        ran = {"iterations": done.get("iterations"), "num_envs": done.get("num_envs"),
               "episodes": next(iter(done["eval"].values()))["episodes"]}
        asked = {k: c[k] for k in ran}
        if ran != asked:
            diff = ", ".join(f"{k} {ran[k]} (asked {asked[k]})" for k in ran if ran[k] != asked[k])
            raise ValueError(f"cell {Path(c['dir']).name} in {out} ran with {diff}; valid: the same "
                             "--iterations / --num-envs / --episodes, or another --out")
        results.append(done)
    print(f"compare: {len(cells)} cells, {len(results)} already done, {len(todo)} to run")
    if executor == "ray":
        from .ray_executor import run_cells_on_ray
        results += run_cells_on_ray(todo, args.address)
    elif todo:
        import multiprocessing as mp
        workers = max(1, min(os.cpu_count() or 1, len(todo)))
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init, initargs=(os.getpid(),)) as pool:
            futs = {pool.submit(run_cell, c): c for c in todo}
            for f in as_completed(futs):
                r = f.result()
                print(f"  done: {futs[f]['dir']}: " + ", ".join(
                    f"{b} {e['success_rate']:.1f}%" for b, e in r["eval"].items()))
                results.append(r)
    rows = summarize(results, methods, backends_, terrains)
    write_tables(out, rows, terrains)
    plot_training(out, {Path(c["dir"]).name: c["dir"] for c in cells})
    print(f"wrote {out / 'results.md'}, results.csv, results.json and plots")
    return 0
