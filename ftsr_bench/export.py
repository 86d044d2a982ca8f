"""Export the deployable student policy (proprioception o_t + history only)."""
from __future__ import annotations

from pathlib import Path

import torch

from .atomic import replacing
from .evaluate import policy_from_checkpoint
from .learn.networks import StudentPolicy


def export(checkpoint, fmt: str, out) -> Path:
    if fmt not in ("onnx", "torchscript"):
        raise ValueError(f"unknown format {fmt!r}; valid choices: onnx, torchscript")
    ac, task_cfg, _, _ = policy_from_checkpoint(checkpoint)
    model = StudentPolicy(ac).eval()
    n_obs = ac.norm["policy"].mean.shape[0] if ac.normalize else ac.actor[0].in_features - ac.latent
    ex = (torch.zeros(1, n_obs), torch.zeros(1, n_obs * task_cfg.history))
    out = Path(out)
    with replacing(out) as tmp:
        if fmt == "torchscript":
            traced = torch.jit.trace(model, ex)
            traced.save(str(tmp))
        else:
            torch.onnx.export(model, ex, str(tmp), input_names=["obs", "history"], output_names=["action"],
                              dynamic_axes={"obs": {0: "batch"}, "history": {0: "batch"}, "action": {0: "batch"}},
                              dynamo=False)
    return out
