"""Where a checkpoint's unassisted episodes end, per fallen pose: stood (base above the success
height), sat (trunk within 25 deg of upright with the base below 0.3 m: upright on the ground, a
dead end for this robot), lying (trunk tilted more than 60 deg, base below 0.3 m) or between;
and the share of episodes whose longest stretch lying idle (trunk on the ground, base below the
first stage height: the training task's rule) passed IDLE_S, where Table II's termination term
would end them (the checkpoint's own task.idle_s by default).
Flat MuJoCo, the evaluation protocol's task, the student policy, no help (or a fixed one):
python scripts/end_states.py CHECKPOINT [ENVS_PER_POSE] [SECONDS] [ASSIST_SCALE] [IDLE_S]"""
import dataclasses
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import numpy as np

from ftsr_bench.evaluate import eval_config, policy_actions, policy_from_checkpoint, with_fixed_assist
from ftsr_bench.rotations import tilt_of
from ftsr_bench.config import POSES
from ftsr_bench.task import POLICY_DT, FallRecoveryTask

SAT_TILT, LYING_TILT, LOW = 25.0, 60.0, 0.3   # deg, deg, m

ckpt = sys.argv[1]
n = int(sys.argv[2]) if len(sys.argv) > 2 else 16
seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 6.0
assist = float(sys.argv[4]) if len(sys.argv) > 4 and sys.argv[4] != "none" else None
ac, cfg, _, _ = policy_from_checkpoint(ckpt)
idle_s = float(sys.argv[5]) if len(sys.argv) > 5 else cfg.idle_s
print(f"{ckpt}: {n} episodes per pose, {seconds:g} s, help {assist if assist is not None else 'none'}")
print(f"pose  | stood | sat | lying | between | mean height (m) | lying idle past {idle_s:g} s")
for pose in POSES:
    # the training's stage heights, so that the task's own lying-idle counter uses the training's h1
    # (they enter the rewards and the stage rule, not the observation or the help's target)
    task_cfg = dataclasses.replace(eval_config(cfg, "mujoco", "flat", n, 5, pose=pose),
                                   stage_heights=cfg.stage_heights)
    if assist is not None:
        task_cfg = with_fixed_assist(task_cfg, assist)
    task = FallRecoveryTask(task_cfg)
    obs = task.obs
    longest_idle = np.zeros(n, np.int64)
    for _ in range(int(round(seconds / POLICY_DT))):   # shorter than the protocol's episode: no reset
        obs, *_ = task.step(policy_actions(ac, obs))
        longest_idle = np.maximum(longest_idle, task.idle)
    h = task.height.copy()
    tilt = np.degrees(tilt_of(task.state.base_quat))
    stood = h > cfg.curriculum.success_height
    sat = ~stood & (h < LOW) & (tilt < SAT_TILT)
    lying = ~stood & (h < LOW) & (tilt > LYING_TILT)
    print(f"{pose:5} | {stood.sum():5d} | {sat.sum():3d} | {lying.sum():5d} | {(~(stood | sat | lying)).sum():7d} | {h.mean():15.2f} | {(longest_idle * POLICY_DT > idle_s).sum():d}")
    task.backend.close()
