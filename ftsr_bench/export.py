"""Export the deployable student policy (proprioception o_t + history only)."""
from __future__ import annotations

from pathlib import Path

import torch

from .atomic import replacing
from .evaluate import policy_from_checkpoint
from .learn.networks import StudentPolicy


SUFFIXES = {"onnx": (".onnx",), "torchscript": (".pt", ".ts")}


def export(checkpoint, fmt: str, out) -> Path:
    if fmt not in SUFFIXES:
        raise ValueError(f"unknown format {fmt!r}; valid choices: {', '.join(SUFFIXES)}")
    out = Path(out)
    # the default format is torchscript: `--out policy.onnx` alone would write TorchScript there
    if out.suffix not in SUFFIXES[fmt]:
        other = [f for f, sx in SUFFIXES.items() if out.suffix in sx]
        hint = f", or --format {other[0]} for {out.suffix}" if other else ""
        raise ValueError(f"export path {str(out)!r} does not fit format {fmt!r}; valid: a path ending in "
                         f"{' or '.join(SUFFIXES[fmt])}{hint}")
    ac, task_cfg, _, _ = policy_from_checkpoint(checkpoint)
    model = StudentPolicy(ac).eval()
    n_obs = ac.norm["policy"].mean.shape[0] if ac.normalize else ac.actor[0].in_features - ac.latent
    ex = (torch.zeros(1, n_obs), torch.zeros(1, n_obs * task_cfg.history))
    with replacing(out) as tmp:
        if fmt == "torchscript":
            traced = torch.jit.trace(model, ex)
            traced.save(str(tmp))
        else:
            torch.onnx.export(model, ex, str(tmp), input_names=["obs", "history"], output_names=["action"],
                              dynamic_axes={"obs": {0: "batch"}, "history": {0: "batch"}, "action": {0: "batch"}},
                              dynamo=False)
    return out
