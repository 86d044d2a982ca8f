"""Checkpoints: plain tensors and Python containers, saved atomically, loaded with
`weights_only=True` (no pickle code execution), validated before use."""
from __future__ import annotations

import dataclasses
import hashlib
import io
import warnings
from pathlib import Path

import numpy as np
import torch

from .atomic import write_bytes
from .config import DomainRandomization, TaskConfig
from .force import ForceCurriculumConfig, ForceGuidanceConfig
from .learn.config import PPOConfig

FORMAT = "ftsr-bench/1"
# TaskConfig fields added after checkpoints existed, whose default is not what those runs did:
# a checkpoint without the key loads this value (fields absent here load their default, e.g.
# `dr`, the paper's table, which every earlier run sampled). Those runs applied the robot's
# contact coefficients as is.
LEGACY_TASK_FIELDS = {"friction_combine": "robot", "restitution_combine": "robot"}


# read back from files written before save() converted numpy scalars (the per-pose help's
# averages were np.float64): the numpy scalar reconstructor with the float dtypes only, which
# rebuilds a number from its bytes and runs no other code
_LEGACY_NUMPY_GLOBALS = [(getattr(np, "_core", None) or np.core).multiarray.scalar, np.dtype,
                         np.dtypes.Float64DType, np.dtypes.Float32DType]   # numpy 2's path, 1.x's


class CheckpointError(ValueError):
    pass


def _python_scalars(x):
    """The state with every numpy scalar as the Python number it holds (tensors and arrays as
    they are), so that torch.load(weights_only=True) can read it back whatever produced it."""
    if isinstance(x, dict):
        return {k: _python_scalars(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_python_scalars(v) for v in x)
    if isinstance(x, np.generic):
        return x.item()
    return x


def _plain(x):
    if dataclasses.is_dataclass(x):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def _tuples(d, cls):
    """Rebuild a frozen dataclass from plain values (lists back to tuples)."""
    kw = {}
    prefix = {TaskConfig: "task.", PPOConfig: "ppo."}.get(cls)
    if prefix:   # settings since removed: read where they were off, refused where on
        from .recipe import drop_removed
        d = drop_removed(d, prefix, "checkpoint")
        if isinstance(d.get("force"), dict):
            d = {**d, "force": drop_removed(d["force"], "task.force.", "checkpoint")}
    for f in dataclasses.fields(cls):
        if f.name not in d:
            continue
        v = d[f.name]
        if f.name == "force":
            v = ForceGuidanceConfig(**v)
        elif f.name == "curriculum":
            v = ForceCurriculumConfig(**v)
        elif f.name == "dr":
            v = _tuples(v, DomainRandomization)
        elif isinstance(v, list):
            v = tuple(v)
        kw[f.name] = v
    return cls(**kw)


def non_finite_tensors(tensors: dict) -> list[str]:
    """The names of the floating-point tensors in `tensors` that hold a NaN or an infinity."""
    return [k for k, v in tensors.items()
            if isinstance(v, torch.Tensor) and v.is_floating_point() and not bool(torch.isfinite(v).all())]


def save(path, method: str, task_cfg: TaskConfig, ppo_cfg: PPOConfig, learner_state: dict,
         weights_only: bool = False, extra: dict | None = None):
    """Writes a checkpoint atomically; refuses a policy with non-finite weights (a diverged update),
    so that the last good checkpoint is never replaced by one that cannot act."""
    bad = non_finite_tensors(learner_state.get("policy") or {})
    if bad:
        raise CheckpointError(f"not saving {str(path)!r}: the policy's weights are not finite in {len(bad)} "
                              f"tensor(s) ({', '.join(bad[:3])}); the training diverged, the last checkpoint is kept")
    d = {"format": FORMAT, "method": method, "task_config": _plain(task_cfg),
         "ppo_config": _plain(ppo_cfg), "extra": extra or {}}
    if weights_only:
        d["state"] = {"policy": learner_state["policy"], "task": learner_state.get("task", {}),
                      "iteration": learner_state["iteration"]}
    else:
        d["state"] = learner_state
    d["state"], d["extra"] = _python_scalars(d["state"]), _python_scalars(d["extra"])
    # the payload is itself a torch file; its SHA-256 travels beside it so that any changed
    # byte is detected (torch's zip reader does not check CRCs)
    buf = io.BytesIO()
    torch.save(d, buf)
    payload = buf.getvalue()
    # serialized in memory and written by atomic.write_bytes: torch's file writer reports a full
    # disk as "[enforce fail at inline_container.cc] unexpected pos", without the path
    outer = io.BytesIO()
    torch.save({"format": FORMAT, "sha256": hashlib.sha256(payload).hexdigest(), "payload": payload}, outer)
    write_bytes(path, outer.getvalue())


PROJECT_ROOT = Path(__file__).resolve().parent.parent


def locate(path) -> Path:
    """`path` as given, or, when that does not exist and it is relative, under the project root
    (a preset's warm start, e.g. checkpoints/walk_pretrain_wheeled_biped.pt, from any folder)."""
    path = Path(path)
    if not path.exists() and not path.is_absolute() and (PROJECT_ROOT / path).exists():
        return PROJECT_ROOT / path
    return path


def load(path):
    """-> (dict, TaskConfig, PPOConfig). Raises CheckpointError with a one-line reason."""
    path = Path(path)
    if path.is_dir():   # e.g. a run directory: name the file it holds
        hint = f"; valid: a checkpoint file, e.g. {str(path / 'checkpoint_last.pt')!r}" \
            if (path / "checkpoint_last.pt").is_file() else "; valid: a checkpoint file"
        raise CheckpointError(f"checkpoint {str(path)!r} is a directory{hint}")
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    def corrupt(e):
        text = str(e).strip()
        # torch's safe unpickler wraps its reason in a paragraph of advice; keep only the reason
        if "WeightsUnpickler error:" in text:
            reason = text.split("WeightsUnpickler error:", 1)[1].split("Check the documentation", 1)[0]
            reason = reason.split(" Please use", 1)[0]   # not the advice to allow the global
            text = "the safe unpickler refused it: " + " ".join(reason.split())
        first = text.splitlines()[0] if text else type(e).__name__
        first = first.split(". ", 1)[0]   # the reason, not what follows (miniz: "This is an internal ...")
        return CheckpointError(f"checkpoint {str(path)!r} is corrupt or not an ftsr-bench checkpoint "
                               f"({first[:160]})")
    try:
        with warnings.catch_warnings():
            # a foreign pickle (protocol > 2) makes torch warn before it refuses it: the error
            # below is the one line the user needs
            warnings.filterwarnings("ignore", message="Detected pickle protocol", category=UserWarning)
            outer = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means the same to the user
        raise corrupt(e) from None
    if not isinstance(outer, dict) or outer.get("format") != FORMAT or not isinstance(outer.get("payload"), bytes):
        raise CheckpointError(f"checkpoint {str(path)!r} is not an ftsr-bench checkpoint (expected format {FORMAT!r})")
    if hashlib.sha256(outer["payload"]).hexdigest() != outer.get("sha256"):
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt: its SHA-256 does not match (tampered or truncated)")
    try:
        with torch.serialization.safe_globals(_LEGACY_NUMPY_GLOBALS):
            d = torch.load(io.BytesIO(outer["payload"]), map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001
        raise corrupt(e) from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {str(path)!r} is not an ftsr-bench checkpoint "
                              f"(format {d.get('format') if isinstance(d, dict) else type(d).__name__!r}, "
                              f"expected {FORMAT!r})")
    if isinstance(d.get("task_config"), dict):
        d["task_config"] = {**LEGACY_TASK_FIELDS, **d["task_config"]}
    policy = d.get("state", {}).get("policy") if isinstance(d.get("state"), dict) else None
    bad = non_finite_tensors(policy) if isinstance(policy, dict) else []
    if bad:
        raise CheckpointError(f"checkpoint {str(path)!r} has non-finite policy weights in {len(bad)} tensor(s) "
                              f"({', '.join(bad[:3])}); valid: a checkpoint of a run that had not diverged")
    try:
        task_cfg = _tuples(d["task_config"], TaskConfig)
        ppo_cfg = _tuples(d["ppo_config"], PPOConfig)
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"checkpoint {str(path)!r} has an invalid configuration: {str(e).splitlines()[0]}") from None
    return d, task_cfg, ppo_cfg
