"""How a checkpoint rises: base height, trunk tilt (angle of the body z axis from world z) and
the heading of that axis in the ground plane, every 0.1 s of evaluation episodes from one pose
(flat MuJoCo, the evaluation protocol's task, the student policy):
python scripts/rise_trace.py CHECKPOINT [POSE] [ENVS] [SECONDS] [ASSIST_SCALE]
ASSIST_SCALE: Eq. 4's help at that fixed s (default none), to see what the help changes."""
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import numpy as np

from ftsr_bench.evaluate import eval_config, policy_actions, policy_from_checkpoint, with_fixed_assist
from ftsr_bench.rotations import body_z_axis
from ftsr_bench.task import POLICY_DT, FallRecoveryTask

ckpt = sys.argv[1]
pose = sys.argv[2] if len(sys.argv) > 2 else "back"
n = int(sys.argv[3]) if len(sys.argv) > 3 else 4
seconds = float(sys.argv[4]) if len(sys.argv) > 4 else 3.0
assist = float(sys.argv[5]) if len(sys.argv) > 5 else None
ac, cfg, _, _ = policy_from_checkpoint(ckpt)
task_cfg = eval_config(cfg, "mujoco", "flat", n, 5, pose=pose)
if assist is not None:
    task_cfg = with_fixed_assist(task_cfg, assist)
task = FallRecoveryTask(task_cfg)
every = int(round(0.1 / POLICY_DT))   # policy steps between printed rows
obs = task.obs
print("t (s) | base height (m) | tilt (deg) | heading of the body z axis (deg), per env")
for k in range(int(round(seconds / POLICY_DT))):
    obs, *_ = task.step(policy_actions(ac, obs))
    if k % every == 0:
        bz = body_z_axis(task.state.base_quat)
        tilt = np.degrees(np.arccos(np.clip(bz[:, 2], -1, 1)))
        heading = np.degrees(np.arctan2(bz[:, 1], bz[:, 0]))
        print(f"{(k + 1) * POLICY_DT:4.1f} | " + " ".join(f"{h:4.2f}" for h in task.height) + " | "
              + " ".join(f"{a:4.0f}" for a in tilt) + " | " + " ".join(f"{a:5.0f}" for a in heading))
task.backend.close()
