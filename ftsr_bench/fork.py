"""`ftsr-bench fork`: branch a run at one of its kept checkpoints with some settings changed, to
continue it with `ftsr-bench train --resume --out OUT` (an exact resume: the rollout, optimizer,
task and RNG state of that checkpoint, the changed settings, nothing else).

    ftsr-bench fork --checkpoint runs/X/checkpoint_01050.pt --set task.assist_split_below=0.2 --out runs/Y

Each change is a task.* or ppo.* setting by its dotted key (ftsr_bench.recipe; run.* settings are
the resume's own flags). The source run's progress.csv, eval.csv and config.json come along (the
resume drops their rows after the checkpoint, so the training clock `time/train_total_s` goes on
from the source's), and config.json gets "fork": the source checkpoint, its SHA-256 and the changes.
Bad input (an unknown key, a value the configs refuse, an OUT that exists) is one line and exit
code 2, with nothing written: the new folder appears whole or not at all.

Why: the training here is deterministic on one machine type. A change that does nothing before
some point of a run (a rule that first acts when the help falls to a level) gives, from the
checkpoint before that point, the run a fresh start with the change would give, in the time of
the part after it.
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

from . import checkpoint
from .atomic import write_json
from .recipe import RecipeError, _apply, check_key, coerce, parse_set, schema


def fork(src, out, sets) -> str:
    src, out = Path(src), Path(out)
    if not sets:
        raise RecipeError("no --set given; valid: one or more --set KEY=VALUE of task.* or ppo.* settings")
    d, task_cfg, ppo_cfg = checkpoint.load(src)
    keys = schema()
    changes = {}
    for text in sets:
        k, v = parse_set(text)
        check_key(k, keys)
        if not k.startswith(("task.", "ppo.")):
            raise RecipeError(f"setting {k} is the run's, not the checkpoint's; valid: a task.* or ppo.* key "
                              "(give run settings to `train --resume`)")
        changes[k] = coerce(v, keys[k][0], k)
    task_cfg, ppo_cfg = _apply(task_cfg, ppo_cfg, changes)
    if out.exists():
        raise RecipeError(f"out {str(out)!r} exists; valid: a path that does not exist yet")
    # built beside OUT and renamed into place: a failure leaves no half-made run to resume
    tmp = out.with_name(out.name + ".fork-tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        for name in ("progress.csv", "eval.csv"):
            if (src.parent / name).is_file():
                shutil.copyfile(src.parent / name, tmp / name)
        cfg_path = src.parent / "config.json"
        config = json.loads(cfg_path.read_text()) if cfg_path.is_file() else {}
        config["fork"] = {"from": str(src), "sha256": hashlib.sha256(src.read_bytes()).hexdigest(),
                          "iteration": d["state"]["iteration"],
                          "changes": {k: list(v) if isinstance(v, tuple) else v for k, v in changes.items()}}
        write_json(tmp / "config.json", config)
        checkpoint.save(tmp / "checkpoint_last.pt", d["method"], task_cfg, ppo_cfg, d["state"], extra=d["extra"])
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return f"{out}: {src} at iteration {d['state']['iteration']} with " + \
        ", ".join(f"{k}={v!r}" for k, v in changes.items())
