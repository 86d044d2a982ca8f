"""Unitree G1, 23 actuated joints, from example-robot-data's `g1_29dof_rev_1_0.urdf`.

The waist roll/pitch and wrist pitch/yaw joints are locked (made fixed), as in HoST and the
paper. The data folder is found from the installed example-robot-data package; a processed
copy of the URDF (locked joints, absolute mesh paths, a <mujoco> compiler element) is written
atomically to a cache folder (`$FTSR_BENCH_CACHE`, default `~/.cache/ftsr-bench`).
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import os
import re
from pathlib import Path

from .spec import RobotSpec

URDF_NAME = "g1_29dof_rev_1_0.urdf"
LOCKED = ("waist_roll_joint", "waist_pitch_joint", "left_wrist_pitch_joint", "left_wrist_yaw_joint",
          "right_wrist_pitch_joint", "right_wrist_yaw_joint")
LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll")
JOINTS = tuple(f"left_{j}_joint" for j in LEG) + tuple(f"right_{j}_joint" for j in LEG) + \
    ("waist_yaw_joint",) + tuple(f"left_{j}_joint" for j in ARM) + tuple(f"right_{j}_joint" for j in ARM)
DEFAULT = {"hip_pitch": -0.1, "knee": 0.3, "ankle_pitch": -0.2, "elbow": 0.3}
# HoST's PD gains (docs/reference.md): hip 150/4, knee 200/6, ankle 40/2, the rest 100/4
GAINS = {"hip_pitch": (150, 4), "hip_roll": (150, 4), "hip_yaw": (150, 4), "knee": (200, 6),
         "ankle_pitch": (40, 2), "ankle_roll": (40, 2)}


def data_dir() -> Path:
    """example-robot-data's robots folder, located from the installed distribution."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:
        raise RuntimeError("example-robot-data is not installed; run `make test` or "
                           "`pip install example-robot-data`") from e
    for f in dist.files or ():
        if f.name == URDF_NAME:
            return Path(dist.locate_file(f)).resolve().parents[2]
    raise RuntimeError(f"{URDF_NAME} not found in the installed example-robot-data")


def _limits(urdf: str) -> dict[str, tuple[float, float]]:
    out = {}
    for m in re.finditer(r'<joint name="([^"]+)" type="revolute">(.*?)</joint>', urdf, re.S):
        lim = re.search(r'effort="([^"]+)" velocity="([^"]+)"', m.group(2))
        out[m.group(1)] = (float(lim.group(1)), float(lim.group(2)))
    return out


def processed_urdf() -> tuple[Path, str]:
    robots_dir = data_dir()
    src = robots_dir / "g1_description" / "urdf" / URDF_NAME
    text = src.read_text()
    for j in LOCKED:
        text = text.replace(f'<joint name="{j}" type="revolute">', f'<joint name="{j}" type="fixed">')
    text = text.replace("package://example-robot-data/robots/", str(robots_dir) + "/")
    # empty sensor-frame links: PyBullet would give each a default 1 kg, MuJoCo 0 kg; make them
    # 1 g each (as the URDF's own pelvis_contour_link) in both, so both see 33.345 kg; lighter
    # frames made PyBullet's articulated solver blow up in free fall
    text = re.sub(r'<link name="([^"]+)"></link>',
                  r'<link name="\1"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/>'
                  r'<inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial></link>', text)
    text = text.replace('<robot name="g1_29dof_rev_1_0">',
                        '<robot name="g1_23dof">\n  <mujoco><compiler discardvisual="false" '
                        'fusestatic="false"/></mujoco>', 1)
    cache = Path(os.environ.get("FTSR_BENCH_CACHE", Path.home() / ".cache" / "ftsr-bench"))
    digest = hashlib.sha1(text.encode()).hexdigest()[:10]
    out = cache / f"g1_23dof_{digest}.urdf"
    if not out.exists():
        cache.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        tmp.replace(out)
    return out, src.read_text()


def spec() -> RobotSpec:
    path, original = processed_urdf()
    lim = _limits(original)
    short = [re.sub(r"^(left_|right_)|_joint$", "", j) for j in JOINTS]
    kp = tuple(float(GAINS.get(s, (100, 4))[0]) for s in short)
    kd = tuple(float(GAINS.get(s, (100, 4))[1]) for s in short)
    return RobotSpec(
        name="g1_23dof",
        urdf_path=str(path),
        base_link="pelvis",
        joint_names=JOINTS,
        wheel_joints=(),
        default_joint_pos=tuple(DEFAULT.get(s, 0.0) for s in short),
        kp=kp, kd=kd,
        effort_limit=tuple(lim[j][0] for j in JOINTS),
        velocity_limit=tuple(lim[j][1] for j in JOINTS),
        action_scale=(0.25,) * len(JOINTS),
        armature=(0.01,) * len(JOINTS),
        damping=(0.1,) * len(JOINTS),
        foot_links=("left_ankle_roll_link", "right_ankle_roll_link"),
        trunk_links=("pelvis_contour_link", "torso_link", "head_link", "left_shoulder_roll_link", "right_shoulder_roll_link"),
        nominal_height=0.75,
        stage_heights=(0.35, 0.55, 0.72),
        success_height=0.70,
        fall_height=0.30,
        total_mass=0.0,
    )
