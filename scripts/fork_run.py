"""Branch a run at one of its kept checkpoints with some settings changed, to continue it with
`ftsr-bench train --resume --out OUT ...` (an exact resume: the rollout, optimizer, task and RNG
state of that checkpoint, the changed settings, nothing else).

    python scripts/fork_run.py runs/X/checkpoint_01050.pt runs/Y assist_split_below=0.2

Each change is FIELD=VALUE of TaskConfig (task.FIELD) or PPOConfig (ppo.FIELD), bare FIELD
where one of them alone has it; VALUE is read as JSON (0.2, null, true, [1, 2]). The source
run's progress.csv, eval.csv and config.json come along (the resume drops their rows after the
checkpoint, so the training clock `time/train_total_s` goes on from the source's), and
config.json gets "fork": the source checkpoint, its SHA-256 and the changes.

Bad input (an unknown field, a value the configs refuse, an OUT that exists) is one line on
stderr and exit code 2, with nothing written: the new folder appears whole or not at all.

Why: the training here is deterministic on one machine type. A change that does nothing
before some point of a run (a rule that first acts when the help falls to a level) gives, from
the checkpoint before that point, the run a fresh start with the change would give, in the
time of the part after it."""
import dataclasses
import hashlib
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ftsr_bench import checkpoint  # noqa: E402
from ftsr_bench.atomic import write_json  # noqa: E402


class ForkError(ValueError):
    """A bad argument: one line naming the value and what is valid."""


def _changes(args, task_cfg, ppo_cfg):
    task_fields = {f.name for f in dataclasses.fields(task_cfg)}
    ppo_fields = {f.name for f in dataclasses.fields(ppo_cfg)}
    task, ppo = {}, {}
    for a in args:
        name, eq, text = a.partition("=")
        if not eq:
            raise ForkError(f"change {a!r} is not FIELD=VALUE")
        try:
            value = json.loads(text)
        except ValueError:
            raise ForkError(f"change {a!r}: value {text!r} is not JSON (e.g. 0.2, null, true, [1, 2])")
        if isinstance(value, list):
            value = tuple(value)
        where, _, field = name.rpartition(".")
        if where not in ("", "task", "ppo"):
            raise ForkError(f"change {a!r}: {where!r} is not valid; valid: task.FIELD, ppo.FIELD or FIELD")
        in_task, in_ppo = field in task_fields, field in ppo_fields
        if where == "task" and in_task or where == "" and in_task and not in_ppo:
            task[field] = value
        elif where == "ppo" and in_ppo or where == "" and in_ppo and not in_task:
            ppo[field] = value
        elif where == "" and in_task and in_ppo:
            raise ForkError(f"change {a!r}: {field!r} is in both configs; valid: task.{field} or ppo.{field}")
        else:
            raise ForkError(f"change {a!r}: no field {field!r}; valid: a TaskConfig or PPOConfig field")
    return task, ppo


def main(argv):
    if len(argv) < 3:
        raise ForkError(f"{len(argv)} arguments; valid: SRC_CHECKPOINT OUT FIELD=VALUE [FIELD=VALUE ...]")
    src, out, args = Path(argv[0]), Path(argv[1]), argv[2:]
    d, task_cfg, ppo_cfg = checkpoint.load(src)
    task, ppo = _changes(args, task_cfg, ppo_cfg)
    try:   # the configs validate themselves
        task_cfg, ppo_cfg = dataclasses.replace(task_cfg, **task), dataclasses.replace(ppo_cfg, **ppo)
    except (TypeError, ValueError) as e:
        raise ForkError(f"changes {' '.join(args)}: {e}") from None
    if out.exists():
        raise ForkError(f"out {str(out)!r} exists; valid: a path that does not exist yet")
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
                          "iteration": d["state"]["iteration"], "task": task, "ppo": ppo}
        write_json(tmp / "config.json", config)
        checkpoint.save(tmp / "checkpoint_last.pt", d["method"], task_cfg, ppo_cfg, d["state"], extra=d["extra"])
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{out}: {src} at iteration {d['state']['iteration']} with {task or ''} {ppo or ''}".rstrip())


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except (ForkError, checkpoint.CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
