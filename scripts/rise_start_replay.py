"""Unassisted success of a policy from the states of a rise bank, by start height and tilt
(diagnostic for `--rise-starts`): python scripts/rise_start_replay.py CHECKPOINT [BANK_CHECKPOINT]
[--envs N] [--seconds S] [--seed K]

Every env starts from a state drawn uniformly from the bank saved in BANK_CHECKPOINT (default:
CHECKPOINT's own), on the evaluation protocol's flat MuJoCo task (no help, DR on), and the
policy's mean action drives it for S seconds (default 3). A start succeeds when the base is
above the success height at the end without the episode having ended."""
import argparse
import dataclasses
import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import numpy as np

from ftsr_bench.checkpoint import load
from ftsr_bench.evaluate import eval_config, policy_actions, policy_from_checkpoint
from ftsr_bench.task import POLICY_DT, FallRecoveryTask

p = argparse.ArgumentParser(prog="rise_start_replay.py")
p.add_argument("checkpoint")
p.add_argument("bank_checkpoint", nargs="?")
p.add_argument("--envs", type=int, default=512)
p.add_argument("--seconds", type=float, default=3.0)
p.add_argument("--seed", type=int, default=5)
args = p.parse_args()
ac, cfg, _, _ = policy_from_checkpoint(args.checkpoint)
env_state = load(args.bank_checkpoint or args.checkpoint)[0].get("extra", {}).get("env_state", {})
if "rise_bank" not in env_state:
    raise SystemExit(f"{args.bank_checkpoint or args.checkpoint!r} holds no rise bank (trained without --rise-starts)")
rb = {k: v.numpy() for k, v in env_state["rise_bank"].items()}
n = int(rb["counters"][0])
task = FallRecoveryTask(dataclasses.replace(eval_config(cfg, "mujoco", "flat", args.envs, args.seed),
                                            rise_starts=1.0, rise_start_capacity=n))
bank = task.rise_bank
bank.bank[:], bank.bank_pose[:], bank.counters[:] = rb["bank"][:n], rb["bank_pose"][:n], (n, 0, 1)
task.reset_all()   # every env from the bank now
h0, cos0 = task.height.copy(), -task.proj_g[:, 2]
obs, ended = task.obs, np.zeros(args.envs, dtype=bool)
for _ in range(int(round(args.seconds / POLICY_DT))):
    obs, _, _, _, info = task.step(policy_actions(ac, obs))
    if "final_ids" in info:
        ended[info["final_ids"]] = True
ok = ~ended & (task.height > task.spec.success_height)
print(f"{args.envs} starts from {n} bank states: {100 * ok.mean():.1f} % up after {args.seconds:g} s")
for name, x, edges in (("height m", h0, (0, .2, .3, .4, .5, .7)), ("cos tilt", cos0, (-1, 0, .5, .9, 1.01))):
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (x >= lo) & (x < hi)
        print(f"  {name} {lo:5.2f}-{hi:4.2f}: {m.sum():4d} starts, {100 * ok[m].mean() if m.any() else float('nan'):5.1f} % up")
