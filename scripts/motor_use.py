"""How a checkpoint's rise uses its motors: for each leg joint type, the 90th percentile of |qdot|
over the motor's no-load speed and of |tau| over its stall torque during a window of the rise,
the peak summed joint power (sum |tau qdot|) per episode, the peak base height in the window, and
how many episodes are above the success height by the end (flat MuJoCo, the evaluation
protocol's task from one pose, the deterministic student policy, 64 episodes, seed 5):

    python scripts/motor_use.py CHECKPOINT [ASSIST_SCALE] [--pose back] [--window 0.6,1.2] [--seconds 3]

ASSIST_SCALE: Eq. 4's help at that fixed s (default 0, none). On a linear torque-speed line
(backends/actuation.py) a motor's power tau * qdot peaks at half its no-load speed, so a joint
that runs near its no-load speed has almost no torque left to give."""
import argparse
import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import numpy as np

import robots
from ftsr_bench.config import POSES
from ftsr_bench.evaluate import eval_config, policy_actions, policy_from_checkpoint, with_fixed_assist
from ftsr_bench.task import POLICY_DT, FallRecoveryTask

def window(text):
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not START,END in seconds (e.g. 0.6,1.2)") from None
    if not 0 <= a < b:
        raise argparse.ArgumentTypeError(f"{text!r}: need 0 <= START < END")
    return a, b


p = argparse.ArgumentParser(prog="motor_use.py")
p.add_argument("checkpoint")
p.add_argument("assist_scale", nargs="?", type=float, default=0.0)
p.add_argument("--pose", choices=POSES, default="back")
p.add_argument("--window", type=window, default=(0.6, 1.2), help="START,END of the window in seconds")
p.add_argument("--seconds", type=float, default=3.0)
args = p.parse_args()
t0, t1 = args.window
n = 64
ac, cfg, _, _ = policy_from_checkpoint(args.checkpoint)
task_cfg = eval_config(cfg, "mujoco", "flat", n, 5, pose=args.pose)
if args.assist_scale > 0:
    task_cfg = with_fixed_assist(task_cfg, args.assist_scale)
task = FallRecoveryTask(task_cfg)
spec = robots.get(cfg.robot)
effort, v_max = np.array(spec.effort_limit), np.array(spec.velocity_limit)
groups = {}   # leg joint type -> joint indices (the wheels are velocity-controlled, left out)
for j, name in enumerate(spec.joint_names):
    if "wheel" not in name:
        groups.setdefault(name.split("_", 1)[1].removesuffix("_joint"), []).append(j)
speed, torque, power = [], [], []
peak_height = np.zeros(n)
obs = task.obs
for k in range(int(round(args.seconds / POLICY_DT))):
    obs, *_ = task.step(policy_actions(ac, obs))
    if t0 <= (k + 1) * POLICY_DT <= t1:
        s = task.state
        speed.append(np.abs(s.joint_vel) / v_max)
        torque.append(np.abs(s.joint_torque) / effort)
        power.append(np.abs(s.joint_vel * s.joint_torque).sum(1))
        peak_height = np.maximum(peak_height, task.height)
up = task.height > spec.success_height
speed, torque, power = np.array(speed), np.array(torque), np.array(power)
print(f"{args.checkpoint} {args.pose} s={args.assist_scale:g}, window {t0:g}-{t1:g} s:")
for g, idx in groups.items():
    print(f"  {g:6s} |qdot|/v_max p90 {np.quantile(speed[:, :, idx], 0.9):.2f}, "
          f"|tau|/effort p90 {np.quantile(torque[:, :, idx], 0.9):.2f}")
print(f"  peak joint power per episode, median {np.median(power.max(0)):.0f} W; peak base height, "
      f"median {np.median(peak_height):.2f} m; above {spec.success_height} m at {args.seconds:g} s: {up.mean():.0%}")
task.backend.close()
