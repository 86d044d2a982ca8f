"""`ftsr-bench compare`: the benchmark runner. Methods x training backends x seeds; each cell
trains its method's recipe (the preset's budget, warm start and stages, with `--config` /
`--set` laid over every method's), then the protocol (no assist, all four poses, 200 episodes by
default, seed 777) evaluates its final policy on every evaluation terrain in every simulator.

    ftsr-bench compare --config configs/paper_table.toml --out runs/table

A compare recipe is a settings file as `train --config` reads (its `method` key excepted) with
one more table, `[compare]`: methods, backends, terrains (evaluated on), seeds, episodes,
eval_seed, iterations, num_envs; flags given on the command line win over it.

Every `cells/<cell>/result.json` (written atomically) holds the budget the cell was trained with
(iterations, envs, env steps, training minutes, warm start and its SHA-256, the settings laid
over the preset, the stages) and every evaluation; a finished cell is reused only at the same
budget and evaluation, a started one resumes from its last checkpoint (a killed compare loses at
most the iterations in flight). One compare writes a folder at a time (`folder_lock`) and its
workers end with it (`backends.lifeline`). Writes results.md (per-seed values, mean +- std with
>= 2 seeds, IQM with a stratified-bootstrap 95 % interval: `ftsr_bench.stats`), results.json,
index.json (one entry per cell: method, seed, checkpoint, episodes, eval_seed, success per
"backend/terrain") and success_vs_steps.png (each cell's periodic protocol evaluations, eval.csv,
mean and range over seeds per method)."""
from __future__ import annotations

import csv
import itertools
import json
import os
import tomllib
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from . import atomic

# the [compare] table's keys and their defaults (a flag given wins over the table)
OPTIONS = {"methods": "ftsr,no_force", "backends": "mujoco", "terrains": "flat,slope,steps", "seeds": 1,
           "episodes": 200, "eval_seed": 777, "iterations": None, "num_envs": None, "robot": "wheeled_biped"}


def _worker_init(parent_pid: int):
    from backends.lifeline import exit_with_parent
    exit_with_parent(parent_pid)


def cell_recipe(cell: dict):
    from .recipe import resolve
    return resolve(None, [tuple(kv) for kv in cell["sets"]], method=cell["method"], robot=cell["robot"],
                   backend=cell["backend"], num_envs=cell["num_envs"], iterations=cell["iterations"],
                   seed=cell["seed"])


def run_cell(cell: dict) -> dict:
    """Train + evaluate one cell (runs in a worker process)."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch
    torch.set_num_threads(1)
    import baselines
    from .checkpoint import load
    from .evaluate import evaluate_checkpoint
    from .train import train
    out = Path(cell["dir"])
    done = out / "result.json"
    if done.exists():
        return json.loads(done.read_text())
    r = cell_recipe(cell)
    run = r.run
    train(baselines.get(cell["method"]), r.task, r.ppo, run.iterations, out, run.seed, resume=True,
          init_from=run.init_from, reset_std=run.reset_std, checkpoint_every=run.checkpoint_every,
          keep_every=10 ** 9, progress=False, log=lambda *a: None, eval_every=run.eval_every,
          eval_episodes=run.eval_episodes, eval_seed=run.eval_seed, eval_terrain=run.eval_terrain,
          stages=run.stages)
    ckpt = out / "checkpoint_last.pt"
    d, trained, _ = load(ckpt)   # the budget it was trained with (a resume keeps the saved one)
    evals = {f"{b}/{t}": evaluate_checkpoint(ckpt, b, t, cell["episodes"], seed=cell["eval_seed"],
                                             num_envs=min(cell["episodes"], 100))
             for b in cell["eval_backends"] for t in cell["terrains"]}
    progress = list(csv.DictReader(open(out / "progress.csv")))
    started = json.loads((out / "config.json").read_text())["run"]   # the first start's record (train.run_record)
    budget = {"iterations": int(d["state"]["iteration"]), "num_envs": trained.num_envs,
              "env_steps": int(d["state"]["total_steps"]),
              "train_minutes": round(float(progress[-1]["time/train_total_s"]) / 60, 1) if progress else 0.0,
              "init_from": run.init_from, "init_from_sha256": started["init_from_sha256"],
              "stages": [{"from_iteration": st.from_iteration, "settings": st.settings} for st in run.stages]}
    res = {**{k: cell[k] for k in ("method", "backend", "seed", "episodes", "eval_seed")},
           "settings": {k: v for k, v in cell["sets"]}, "budget": budget, "checkpoint": str(ckpt), "eval": evals}
    atomic.write_json(done, res)
    return res


def summarize(results, methods, backends, terrains):
    """One row per method x training backend x evaluation backend x terrain (and "all", the
    terrains together, stratified by terrain), over the cells' seeds."""
    from .stats import summary
    rows = []
    for method, backend in itertools.product(methods, backends):
        cells = sorted((r for r in results if r["method"] == method and r["backend"] == backend),
                       key=lambda r: r["seed"])
        if not cells:
            continue
        for eval_backend in sorted({k.split("/")[0] for c in cells for k in c["eval"]}):
            per_terrain = {}
            for t in terrains:
                ev = [c["eval"][f"{eval_backend}/{t}"] for c in cells if f"{eval_backend}/{t}" in c["eval"]]
                if not ev:
                    continue
                per_terrain[t] = [e["success_rate"] for e in ev]
                row = {"method": method, "train_backend": backend, "eval_backend": eval_backend, "terrain": t,
                       "seeds": [c["seed"] for c in cells], "success_per_seed": per_terrain[t],
                       "success": summary([per_terrain[t]])}
                for k in ("e_feet", "e_smth", "e_engy"):   # over the seeds where any episode succeeded
                    vals = [e[k] for e in ev if e[k] is not None]
                    row[k] = None if not vals else {"mean": float(np.mean(vals)),
                                                    "std": float(np.std(vals, ddof=1)) if len(vals) >= 2 else None}
                rows.append(row)
            if len(per_terrain) > 1:
                rows.append({"method": method, "train_backend": backend, "eval_backend": eval_backend,
                             "terrain": "all", "seeds": [c["seed"] for c in cells],
                             "success": summary(list(per_terrain.values()))})
    return rows


def _pm(s, digits=1):
    if s is None:
        return "/"
    return f"{s['mean']:.{digits}f}" + ("" if s.get("std") is None else f" ± {s['std']:.{digits}f}")


def write_tables(out: Path, rows, results):
    atomic.write_json(out / "results.json", {"rows": rows, "cells": results})
    index = [{"method": r["method"], "seed": r["seed"], "train_backend": r["backend"], "checkpoint": r["checkpoint"],
              "episodes": r["episodes"], "eval_seed": r["eval_seed"],
              "success": {k: round(e["success_rate"], 2) for k, e in r["eval"].items()}}
             for r in sorted(results, key=lambda r: (r["method"], r["backend"], r["seed"]))]
    atomic.write_json(out / "index.json", index)
    md = ["# Comparison", "",
          "The protocol (no assist, the four fallen poses, domain randomization on) on each cell's final policy. "
          "Success in %: mean ± std over seeds (std only with two or more), then the interquartile mean and its "
          "stratified-bootstrap 95 % interval; E_* over the successful episodes, mean over the seeds with any "
          "('/' if none).", "", "## Budgets", "",
          "| method | backend | seeds | iterations | envs | env steps | training minutes (mean) | warm start | stages |",
          "|---|---|---|---|---|---|---|---|---|"]
    for (method, backend), cells in itertools.groupby(sorted(results, key=lambda r: (r["method"], r["backend"])),
                                                      key=lambda r: (r["method"], r["backend"])):
        cells = list(cells)
        b = cells[0]["budget"]
        same = all(c["budget"]["iterations"] == b["iterations"] and c["budget"]["num_envs"] == b["num_envs"]
                   for c in cells)
        md.append(f"| {method} | {backend} | {len(cells)} | {b['iterations'] if same else 'differ'} | "
                  f"{b['num_envs'] if same else 'differ'} | {b['env_steps']:,} | "
                  f"{np.mean([c['budget']['train_minutes'] for c in cells]):.1f} | {b['init_from'] or '-'} | "
                  + ("; ".join(f"from {st['from_iteration']}: " + ", ".join(f"{k}={v}" for k, v in st["settings"].items())
                               for st in b["stages"]) or "-") + " |")
    for title, same in (("Trained and evaluated in the same simulator", True),
                        ("Sim-to-sim: trained in one simulator, evaluated in the other", False)):
        md += ["", f"## {title}", "",
               "| method | trained | evaluated | terrain | success per seed | mean ± std | IQM [95 % CI] | E_feet | "
               "E_smth | E_engy |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if (r["train_backend"] == r["eval_backend"]) != same:
                continue
            s = r["success"]
            lo, hi = s["iqm_ci95"]
            per_seed = " / ".join(f"{v:.1f}" for v in r.get("success_per_seed", [])) or "-"
            metrics = [_pm(r.get(k), 3 if k == "e_smth" else 2) if r["terrain"] != "all" else "" for k in
                       ("e_feet", "e_smth", "e_engy")]
            md.append(f"| {r['method']} | {r['train_backend']} | {r['eval_backend']} | {r['terrain']} | {per_seed} | "
                      f"{_pm(s)} | {s['iqm']:.1f} [{lo:.1f}, {hi:.1f}] | " + " | ".join(metrics) + " |")
    atomic.write_text(out / "results.md", "\n".join(md) + "\n")


def plot_success(out: Path, cells: list[dict]):
    """Protocol success against env steps per method, from each cell's eval.csv (its periodic
    evaluations, on its run.eval_terrain): the mean over seeds and their range."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    by_method = {}
    for c in cells:
        p = Path(c["dir"]) / "eval.csv"
        if not p.exists():
            continue
        rows = [r for r in csv.DictReader(open(p)) if r.get("backend", c["backend"]) == c["backend"]]
        if rows:
            by_method.setdefault(c["method"], []).append(
                {int(r["total_steps"]): float(r["success_rate"]) for r in rows})
    fig, ax = plt.subplots(figsize=(7, 4))
    for method, runs in sorted(by_method.items()):
        steps = sorted(set.intersection(*(set(r) for r in runs)))
        if not steps:
            continue
        y = np.array([[r[s] for s in steps] for r in runs])
        x = np.array(steps) / 1e6
        ax.plot(x, y.mean(0), label=f"{method} ({len(runs)} seed{'s' if len(runs) > 1 else ''})")
        if len(runs) > 1:
            ax.fill_between(x, y.min(0), y.max(0), alpha=0.2)
    ax.set_xlabel("env steps (millions)")
    ax.set_ylabel("protocol success (%)")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    if by_method:
        ax.legend(fontsize=8)
    ax.set_title("success of the deployable policy during training (band: range over seeds)", fontsize=9)
    fig.tight_layout()
    with atomic.replacing(out / "success_vs_steps.png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out / "success_vs_steps.png"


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


def read_compare_recipe(path) -> tuple[dict, list]:
    """({[compare] option: value}, [(dotted key, value)] of the settings laid over every method)."""
    from .recipe import RecipeError, flatten
    path = Path(path)
    if not path.is_file():
        raise RecipeError(f"compare recipe {str(path)!r} does not exist; valid: a .toml file")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise RecipeError(f"compare recipe {str(path)!r} is not valid TOML: {str(e).splitlines()[0]}") from None
    if "method" in data:
        raise RecipeError(f"compare recipe {str(path)!r} sets method; valid: [compare] methods = \"a,b\"")
    options = data.pop("compare", {})
    bad = next((k for k in options if k not in OPTIONS), None)
    if bad is not None:
        raise RecipeError(f"compare recipe {str(path)!r}: unknown [compare] key {bad!r}; valid: {', '.join(OPTIONS)}")
    return options, list(flatten(data).items())


def compare(args) -> int:
    import baselines
    from backends import BACKENDS
    from robots import TASK_BACKENDS
    from backends.terrain import TERRAIN_NAMES

    from .recipe import parse_set
    options, sets = read_compare_recipe(args.config) if getattr(args, "config", None) else ({}, [])
    sets += [parse_set(t) for t in getattr(args, "sets", None) or []]
    opt = {k: (getattr(args, k, None) if getattr(args, k, None) is not None else options.get(k, default))
           for k, default in OPTIONS.items()}
    as_text = lambda v: ",".join(v) if isinstance(v, list) else str(v)   # noqa: E731 - a TOML list or "a,b"
    methods = _parse_list(as_text(opt["methods"]), tuple(baselines.METHODS), "method")
    robot = opt["robot"]
    backends_ = _parse_list(as_text(opt["backends"]), BACKENDS, "backend")
    task_backends = TASK_BACKENDS.get(robot, BACKENDS)   # an unknown robot is named by the cells' config
    wrong = next((b for b in backends_ if b not in task_backends), None)
    if wrong is not None:
        raise ValueError(f"backend {wrong!r} is not valid for robot {robot!r}; valid choices: {', '.join(task_backends)}")
    terrains = _parse_list(as_text(opt["terrains"]), TERRAIN_NAMES, "terrain")
    executor = getattr(args, "executor", "local")
    if getattr(args, "address", None) is not None and executor != "ray":
        raise ValueError(f"address {args.address!r} is for a Ray cluster; valid: --address with --executor ray")
    out = Path(args.out)
    cells = []
    for method, backend, seed in itertools.product(methods, backends_, range(int(opt["seeds"]))):
        cells.append({"method": method, "backend": backend, "seed": seed, "iterations": opt["iterations"],
                      "num_envs": opt["num_envs"], "episodes": int(opt["episodes"]), "eval_seed": int(opt["eval_seed"]),
                      "robot": robot, "sets": [list(kv) for kv in sets], "terrains": terrains,
                      "dir": str(out / "cells" / f"{method}__{backend}__s{seed}"),
                      "eval_backends": list(dict.fromkeys([backend] + list(task_backends)))})
    recipes = [cell_recipe(c) for c in cells]   # every cell's recipe resolves before anything is written
    from .folder_lock import folder_lock, holder_command
    with folder_lock(out, holder_command()):
        return _compare(out, cells, recipes, methods, backends_, terrains, executor, getattr(args, "address", None))


def _started_budget(cell_dir: Path):
    """num_envs of a cell that has started training (its config.json), else None."""
    try:
        return json.loads((cell_dir / "config.json").read_text())["task"]["num_envs"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _compare(out, cells, recipes, methods, backends_, terrains, executor, address):
    (out / "cells").mkdir(parents=True, exist_ok=True)
    todo, results = [], []
    for c, r in zip(cells, recipes):
        result = Path(c["dir"]) / "result.json"
        if not result.exists():
            started = _started_budget(Path(c["dir"]))
            if started is not None and started != r.task.num_envs:   # its resume would keep the saved one
                raise ValueError(f"cell {Path(c['dir']).name} in {out} started training with num_envs {started} "
                                 f"(asked {r.task.num_envs}); valid: the same --num-envs, or another --out")
            todo.append(c)
            continue
        done = json.loads(result.read_text())
        # a finished cell is reused only at this call's budget and evaluation, not silently at another
        ran = {"iterations": done["budget"]["iterations"], "num_envs": done["budget"]["num_envs"],
               "episodes": done["episodes"], "eval_seed": done["eval_seed"],
               "evaluations": sorted(done["eval"]), "settings": done["settings"]}
        asked = {"iterations": r.run.iterations, "num_envs": r.task.num_envs, "episodes": c["episodes"],
                 "eval_seed": c["eval_seed"], "settings": {k: v for k, v in c["sets"]},
                 "evaluations": sorted(f"{b}/{t}" for b in c["eval_backends"] for t in c["terrains"])}
        if json.loads(json.dumps(ran)) != json.loads(json.dumps(asked)):
            diff = ", ".join(f"{k} {ran[k]} (asked {asked[k]})" for k in ran
                             if json.dumps(ran[k]) != json.dumps(asked[k]))
            raise ValueError(f"cell {Path(c['dir']).name} in {out} ran with {diff}; valid: the same budget, "
                             "settings and evaluation, or another --out")
        results.append(done)
    print(f"compare: {len(cells)} cells, {len(results)} already done, {len(todo)} to run")
    if executor == "ray":
        from .ray_executor import run_cells_on_ray
        results += run_cells_on_ray(todo, address)
    elif todo:
        import multiprocessing as mp
        workers = max(1, min(os.cpu_count() or 1, len(todo)))
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                 initializer=_worker_init, initargs=(os.getpid(),)) as pool:
            futs = {pool.submit(run_cell, c): c for c in todo}
            for f in as_completed(futs):
                r = f.result()
                print(f"  done: {futs[f]['dir']}: " + ", ".join(
                    f"{k} {e['success_rate']:.1f}%" for k, e in r["eval"].items()))
                results.append(r)
    rows = summarize(results, methods, backends_, terrains)
    write_tables(out, rows, results)
    plot_success(out, cells)
    print(f"wrote {out / 'results.md'}, results.json, index.json and success_vs_steps.png")
    return 0
