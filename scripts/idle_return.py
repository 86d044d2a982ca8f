"""What Table II's lying-idle termination would change, per fallen pose: the discounted return of
the rest of a training episode from IDLE_S on (the policy's own course, no help, the training
stage's rewards and stage heights) against the termination's one-off reward (its weight at that
stage x dt), i.e. how much dearer the termination would make staying down than it is now.
Flat MuJoCo, the student policy, the checkpoint's episode length and gamma:
python scripts/idle_return.py CHECKPOINT [ENVS_PER_POSE] [IDLE_S]"""
import dataclasses
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import numpy as np

from ftsr_bench.config import POSES
from ftsr_bench.evaluate import eval_config, policy_actions, policy_from_checkpoint
from ftsr_bench.task import POLICY_DT, FallRecoveryTask

ckpt = sys.argv[1]
n = int(sys.argv[2]) if len(sys.argv) > 2 else 32
idle_s = float(sys.argv[3]) if len(sys.argv) > 3 else 3.0
ac, cfg, ppo, _ = policy_from_checkpoint(ckpt)
print(f"{ckpt}: {n} episodes per pose of {cfg.episode_s:g} s, no help, gamma {ppo.gamma}, rest from {idle_s:g} s")
print("pose  | mean height after IDLE_S (m) | reward per step | discounted return of the rest | termination's reward")
for pose in POSES:
    # the protocol's task with the training episode length, stage and stage heights (the rewards' course)
    task_cfg = dataclasses.replace(eval_config(cfg, "mujoco", "flat", n, 99, pose=pose), episode_s=cfg.episode_s,
                                   initial_stage=cfg.initial_stage, stage_heights=cfg.stage_heights)
    task = FallRecoveryTask(task_cfg)
    obs, rewards, heights = task.obs, [], []
    for _ in range(task.max_steps - 1):   # one episode, no reset
        obs, reward, *_ = task.step(policy_actions(ac, obs))
        rewards.append(np.asarray(reward, dtype=np.float64).reshape(n, -1).sum(-1))
        heights.append(task.height.copy())
    rest = np.array(rewards)[int(round(idle_s / POLICY_DT)):]
    ret = (rest * ppo.gamma ** np.arange(len(rest))[:, None]).sum(0)
    term = task.rewards.w[task.rewards.names.index("termination")][task.stage] * POLICY_DT
    print(f"{pose:5} | {np.array(heights)[-len(rest):].mean():29.2f} | {rest.mean():15.4f} | "
          f"{ret.mean():29.2f} | {term:.2f}")
    task.backend.close()
