"""Whose policy gradient a training rollout carries, per fallen pose, and whether the poses' parts
pull against each other: one rollout of a kept checkpoint (its exact training state: envs, help,
rise bank, RNG), its advantages as the update uses them (ppo.compute_advantages), and the
surrogate's first-order gradient at the rollout's policy split by group,

    c_g = -(1 / (T N)) sum_{i in g} A_i grad log pi(a_i | o_i)      (sum_g c_g = the whole gradient)

over the actor's weights (the teacher encoder included; the critics take no part). A group is
the episode's pose and how it started: "help" (an assisted episode with its help above 0),
"none" (a dropout episode, or its pose's help at 0) or "rise" (a rise-state start, by its origin
pose). Printed per group: share of the samples, mean |A|, |c_g| / |sum c|, cos(c_g, the rest's sum)
(negative: to first order, the others' update unlearns the group's), and the cosine between the
group's two halves by env parity, the scale of its sampling noise (near 0: the group's gradient
is mostly noise at this many rollouts, and so is its cosine with the rest); then per pose.

    python scripts/pose_gradients.py CHECKPOINT [ROLLOUTS]

ROLLOUTS (default 1) rollouts are collected in a row, each followed by no update (the policy
stays the checkpoint's), and their groups pooled."""
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import numpy as np
import torch

import baselines
from ftsr_bench import checkpoint
from ftsr_bench.config import POSES
from ftsr_bench.learn.ppo import gaussian_logp
from ftsr_bench.train import build, restore

ckpt = sys.argv[1]
rollouts = int(sys.argv[2]) if len(sys.argv) > 2 else 1
d, task_cfg, ppo_cfg = checkpoint.load(ckpt)
env, learner = build(baselines.get(d["method"]), task_cfg, ppo_cfg, task_cfg.seed)
restore(env, learner, d)
task = env.task

# the group of each env at each step, read before the step (the episode the action belongs to)
KINDS = ("help", "none", "rise")
labels = []
step = env.step


def labelled_step(action):
    ids = np.arange(task_cfg.num_envs)
    kind = np.where(task.rise_start, 2, np.where(task.episode_force_scale(ids) > 0, 0, 1))
    labels.append(task.pose_idx * len(KINDS) + kind)
    return step(action)


env.step = labelled_step
params = [p for n, p in learner.policy.named_parameters() if not n.startswith(("critic", "student_encoder"))]
contrib = {}
samples = {}
abs_adv = {}
for _ in range(rollouts):
    labels.clear()
    b = learner.collect()
    learner.compute_advantages(b)
    T, N = b["dones"].shape
    flat = lambda x: x.reshape(T * N, *x.shape[2:])  # noqa: E731
    obs = learner.policy.prepare({k: flat(v) for k, v in b["obs"].items()})
    obs = {k: v for k, v in obs.items() if k != "history"}
    adv, actions = flat(b["advantages"]), flat(b["actions"])
    g = torch.as_tensor(np.stack(labels).reshape(-1))
    half = torch.as_tensor(np.tile(np.arange(N) % 2, T))   # even and odd envs: two independent halves
    for label in torch.unique(g).tolist():
        for h in (0, 1):
            m = (g == label) & (half == h)
            if not m.any():
                continue
            mean, std, _ = learner.policy({k: v[m] for k, v in obs.items()})
            loss = -(adv[m] * gaussian_logp(actions[m], mean, std)).sum() / (T * N * rollouts)
            grads = torch.autograd.grad(loss, params, allow_unused=True)
            vec = torch.cat([(gr if gr is not None else torch.zeros_like(p)).reshape(-1)
                             for gr, p in zip(grads, params)])
            contrib[label, h] = contrib.get((label, h), 0) + vec
            samples[label] = samples.get(label, 0) + int(m.sum())
            abs_adv[label] = abs_adv.get(label, 0.0) + float(adv[m].abs().sum())


def cos(a, b):
    return float(torch.dot(a, b) / (a.norm() * b.norm() + 1e-12))


zero = torch.zeros_like(next(iter(contrib.values())))
halves = {label: (contrib.get((label, 0), zero), contrib.get((label, 1), zero)) for label in samples}
total = sum(contrib.values())
n_all = sum(samples.values())
print(f"{ckpt}: iteration {learner.iteration}, {rollouts} rollout(s) of {task_cfg.num_envs} envs, "
      f"s {task.force_scale:.2f}, per pose {' '.join(f'{p} {s:.2f}' for p, s in zip(POSES, task.pose_scales))}")
print("group        | samples | mean |A| | |c_g| / |sum c| | cos(c_g, rest) | cos(halves): its own noise")
for label in sorted(samples):
    c = halves[label][0] + halves[label][1]
    name = f"{POSES[label // len(KINDS)]}/{KINDS[label % len(KINDS)]}"
    print(f"{name:12} | {samples[label] / n_all:7.3f} | {abs_adv[label] / samples[label]:8.3f} | "
          f"{float(c.norm() / total.norm()):15.3f} | {cos(c, total - c):+14.3f} | {cos(*halves[label]):+.3f}")
for p, pose in enumerate(POSES):   # a pose's whole part against the other poses'
    a = sum(halves[label][0] for label in samples if label // len(KINDS) == p)
    b = sum(halves[label][1] for label in samples if label // len(KINDS) == p)
    c = a + b
    print(f"{pose:12} | all of its groups: |c| / |sum c| {float(c.norm() / total.norm()):.3f}, "
          f"cos(c, other poses) {cos(c, total - c):+.3f}, cos(halves) {cos(a, b):+.3f}")
