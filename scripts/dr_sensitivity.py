"""Which domain-randomization group a policy's success depends on, per backend: the evaluation
protocol with one DR group at a time held at its nominal value (diagnostic; the protocol itself
always randomizes everything).

python scripts/dr_sensitivity.py CHECKPOINT [--pose P] [--episodes N] [--seed S] [BACKEND ...]
"""
import argparse
import dataclasses
import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from ftsr_bench.config import POSES, DomainRandomization  # noqa: E402
from ftsr_bench.evaluate import evaluate, policy_from_checkpoint  # noqa: E402

# each group's nominal values: friction 1.0 (the ground's), restitution 0 (MuJoCo's default
# contact does not bounce), no mass / CoM offsets, gains and strength 1, the default joint angles
NOMINAL = {
    "friction": dict(friction=(1.0, 1.0)),
    "restitution": dict(restitution=(0.0, 0.0)),
    "friction+restitution": dict(friction=(1.0, 1.0), restitution=(0.0, 0.0)),
    "mass/com": dict(base_mass=(0.0, 0.0), com_x=(0.0, 0.0), com_y=(0.0, 0.0), com_z=(0.0, 0.0)),
    "kp/kd/motor": dict(kp_kd_scale=(1.0, 1.0), motor_strength=(1.0, 1.0)),
    "joint-scale init": dict(joint_scale=(1.0, 1.0)),
    "euler noise": dict(euler_noise=0.0),
    "base velocity": dict(base_vel=0.0),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("backends", nargs="*", default=["mujoco", "pybullet"])
    ap.add_argument("--pose", choices=POSES, default=None)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=777)
    a = ap.parse_intermixed_args()
    ac, cfg, _, _ = policy_from_checkpoint(a.checkpoint)
    for name, kw in {"(all randomized)": {}, **NOMINAL}.items():
        dr = dataclasses.replace(DomainRandomization(), **kw)
        row = []
        for b in a.backends:
            r = evaluate(ac, cfg, b, "flat", a.episodes, a.seed, pose=a.pose, num_envs=a.episodes, dr=dr)
            row.append(f"{b} {r['success_rate']:5.1f} %")
        print(f"{'nominal ' + name if kw else name:30s}", "   ".join(row), flush=True)


if __name__ == "__main__":
    main()
