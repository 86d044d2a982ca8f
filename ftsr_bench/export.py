"""Export the deployable student policy (proprioception o_t + history only).

The exported file carries its input/output contract as JSON (`contract`): the observation's
slots with their scales and joints, the history's frame order, the joint order, default pose,
action scale and clip, the PD gains and the rates, so that a controller can be written from the
file alone. ONNX: the model's metadata property `ftsr_bench`; TorchScript: the extra file
`ftsr_bench.json` (`torch.jit.load(path, _extra_files={"ftsr_bench.json": ""})`).
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import torch

from .atomic import write_bytes
from .evaluate import policy_from_checkpoint
from .learn.networks import StudentPolicy


SUFFIXES = {"onnx": (".onnx",), "torchscript": (".pt", ".ts")}
CONTRACT_KEY = "ftsr_bench"   # ONNX metadata property; TorchScript extra file CONTRACT_KEY + ".json"


def contract(task_cfg, checkpoint_info: dict) -> dict:
    """What a controller needs to run the exported policy: inputs, output and the joint law."""
    import robots
    from backends.base import PHYSICS_DT

    from .task import DECIMATION, POLICY_DT, policy_obs_layout
    spec = robots.get(task_cfg.robot)
    layout = policy_obs_layout(spec)
    n_obs = sum(g["size"] for g in layout)
    wheels = list(spec.wheel_joints)
    return {
        "format": 1, "robot": spec.name, "source": checkpoint_info,
        "policy_hz": round(1 / POLICY_DT), "physics_hz": round(1 / PHYSICS_DT), "pd_substeps": DECIMATION,
        "inputs": {
            "obs": {"shape": ["batch", n_obs], "layout": layout},
            "history": {"shape": ["batch", n_obs * task_cfg.history], "frames": task_cfg.history,
                        "order": "the last H obs, oldest first; the newest frame is obs itself; after a reset "
                                 "the older frames are 0"},
        },
        "output": {"action": {"shape": ["batch", spec.num_joints], "joints": list(spec.joint_names)}},
        "joints": list(spec.joint_names), "wheel_joints": wheels,
        "default_joint_pos": list(spec.default_joint_pos), "action_scale": list(spec.action_scale),
        "action_clip": task_cfg.action_clip, "relative_actions": task_cfg.relative_actions,
        "kp": list(spec.kp), "kd": list(spec.kd), "effort_limit": list(spec.effort_limit),
        "velocity_limit": list(spec.velocity_limit),
        "law": ("a = clip(action, -action_clip, action_clip); legs: q* = default_joint_pos + action_scale * a"
                + (" (relative_actions: q* = q + action_scale * a)" if task_cfg.relative_actions else "")
                + ", tau = kp (q* - q) - kd qdot" + ("; wheels: v* = action_scale * a, tau = kd (v* - qdot)"
                                                    if wheels else "")
                + "; tau recomputed every physics step, clipped by the motor's torque-speed line "
                  "(effort_limit at rest, 0 at velocity_limit while driving)"),
    }


def read_contract(path) -> dict:
    """The contract stored in an exported file (either format)."""
    path = Path(path)
    if path.suffix == ".onnx":
        try:
            import onnx
        except ImportError:
            raise RuntimeError("reading an ONNX file needs the onnx package: pip install 'ftsr-bench[onnx]'") from None
        props = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
        text = props.get(CONTRACT_KEY, "")
    else:
        extra = {CONTRACT_KEY + ".json": ""}
        torch.jit.load(str(path), _extra_files=extra)
        text = extra[CONTRACT_KEY + ".json"]
    if not text:   # another exporter's file, or one of ours from before the contract
        raise ValueError(f"{str(path)!r} holds no {CONTRACT_KEY} contract; valid: a file written by "
                         "`ftsr-bench export`")
    return json.loads(text)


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
    if fmt == "onnx":   # before any work; torch's own message is an ImportError traceback
        try:
            import onnx  # noqa: F401
        except ImportError:
            raise RuntimeError("ONNX export needs the onnx package: pip install 'ftsr-bench[onnx]'") from None
    ac, task_cfg, _, d = policy_from_checkpoint(checkpoint)
    model = StudentPolicy(ac).eval()
    n_obs = ac.norm["policy"].mean.shape[0] if ac.normalize else ac.actor[0].in_features - ac.latent
    info = contract(task_cfg, {"checkpoint": Path(checkpoint).name, "method": d["method"],
                               "iteration": int(d["state"].get("iteration", 0))})
    assert info["inputs"]["obs"]["shape"][1] == n_obs, (info["inputs"]["obs"]["shape"], n_obs)
    text = json.dumps(info)
    ex = (torch.zeros(1, n_obs), torch.zeros(1, n_obs * task_cfg.history))
    # serialized in memory, written by atomic.write_bytes: torch's TorchScript writer aborts the
    # whole process on a full disk ("terminate called after throwing an instance of 'c10::Error'")
    buf = io.BytesIO()
    if fmt == "torchscript":
        traced = torch.jit.trace(model, ex)
        torch.jit.save(traced, buf, _extra_files={CONTRACT_KEY + ".json": text})
        data = buf.getvalue()
    else:
        import onnx
        torch.onnx.export(model, ex, buf, input_names=["obs", "history"], output_names=["action"],
                          dynamic_axes={"obs": {0: "batch"}, "history": {0: "batch"}, "action": {0: "batch"}},
                          dynamo=False)
        m = onnx.load_from_string(buf.getvalue())
        onnx.helper.set_model_props(m, {CONTRACT_KEY: text})
        data = m.SerializeToString()
    write_bytes(out, data)
    return out
