"""Left-right mirror symmetry of the fall-recovery task, as signed permutations.

Mirroring the world in its x-z plane (y -> -y) maps every trajectory of the task to another
valid one: both robots are left-right symmetric, the four fallen poses map onto each other (left
<-> right, front and back onto themselves), Eq. 4's wrench (vertical lift, shortest-arc upright
torque) is equivariant, and every reward term and both constraint costs are invariant. Each
observation group and the action then mirror by a signed permutation y = x[..., perm] * sign:

| quantity                          | kind        | mirror                        |
|-----------------------------------|-------------|-------------------------------|
| world or body vector (v, F, g)    | polar       | (x, -y, z)                    |
| angular velocity, torque          | pseudo      | (-x, y, -z)                   |
| quaternion (w, x, y, z)           | rotation    | (w, -x, y, -z)  (M R M)       |
| command (vx, vy, yaw rate)        |             | (vx, -vy, -yaw rate)          |
| joint i (position, velocity, a)   | left<->right| partner joint, -1 for roll/yaw axes |
| feet (contact forces)             | left<->right| partner foot, then polar      |
| height map (x, y) grid            |             | the grid point (x, -y)        |

Used by the learner's symmetry terms (`PPOConfig.symmetry = "augment"`, `PPO.mirror_losses`:
a mirror loss on the actor's mean, Mittal et al. 2024, and every rollout sample's mirror image
in the critics' and E_s's regressions); `tests/test_symmetry.py` checks the maps against the
simulator (a mirrored start state stepped with mirrored actions gives the mirrored
observations and the same rewards and costs).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POLAR = (1.0, -1.0, 1.0)
PSEUDO = (-1.0, 1.0, -1.0)
QUAT = (1.0, -1.0, 1.0, -1.0)


@dataclass(frozen=True)
class SignedPermutation:
    """y = x[..., perm] * sign (numpy or torch, any leading axes)."""
    perm: np.ndarray
    sign: np.ndarray

    def __post_init__(self):
        n = len(self.perm)
        if sorted(self.perm.tolist()) != list(range(n)) or len(self.sign) != n:
            raise ValueError(f"not a signed permutation of {n} slots: perm {self.perm.tolist()}")

    def __call__(self, x):
        return x[..., self.perm] * self.sign

    def __len__(self):
        return len(self.perm)

    @staticmethod
    def concat(*parts: "SignedPermutation") -> "SignedPermutation":
        perms, signs, off = [], [], 0
        for p in parts:
            perms.append(p.perm + off)
            signs.append(p.sign)
            off += len(p)
        return SignedPermutation(np.concatenate(perms), np.concatenate(signs))

    @staticmethod
    def signs(values) -> "SignedPermutation":
        v = np.asarray(values, dtype=np.float64)
        return SignedPermutation(np.arange(len(v)), v)

    def tile(self, k: int) -> "SignedPermutation":
        """The same map on k consecutive blocks (a stacked history)."""
        return SignedPermutation.concat(*([self] * k))


def _partner(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[len("left_"):]
    if name.startswith("right_"):
        return "left_" + name[len("right_"):]
    return name


def joint_mirror(joint_names, roll_axis_joints=()) -> SignedPermutation:
    """Joint i's mirror is its left/right partner; joints about the x or z axis (roll, yaw, and
    those named in `roll_axis_joints`, e.g. the wheeled biped's hip, whose axis is x) change sign."""
    names = list(joint_names)
    perm = np.array([names.index(_partner(n)) for n in names])
    sign = np.array([-1.0 if ("roll" in n or "yaw" in n or n in roll_axis_joints) else 1.0 for n in names])
    # the sign belongs to the target slot's joint; partners share their axis kind
    return SignedPermutation(perm, sign[perm])


def link_mirror(link_names) -> np.ndarray:
    names = list(link_names)
    return np.array([names.index(_partner(n)) for n in names])


def grid_mirror(nx: int, ny: int) -> SignedPermutation:
    """A row-major (x index, y index) grid with y symmetric about 0: point (x, y) <- (x, -y)."""
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    return SignedPermutation((ix * ny + (ny - 1 - iy)).ravel(), np.ones(nx * ny))


def vectors(link_perm, kind) -> SignedPermutation:
    """k 3-vectors per link (flattened link-major), links permuted, each vector mirrored."""
    k = len(link_perm)
    perm = (np.asarray(link_perm)[:, None] * 3 + np.arange(3)).ravel()
    return SignedPermutation(perm, np.tile(np.asarray(kind, dtype=np.float64), k))


def observation_maps(spec, joints: SignedPermutation, leg_idx, grid_shape, critic_sees_wrench: bool,
                     history: int) -> dict:
    """The left-right mirror of the task's observation groups and action as signed permutations
    (slot layouts in task.py's docstring). joints: `joint_mirror` of the spec's joints."""
    legs = list(leg_idx)
    leg = SignedPermutation(np.array([legs.index(joints.perm[i]) for i in legs]), joints.sign[legs])
    sg = SignedPermutation.signs
    policy = SignedPermutation.concat(sg(PSEUDO), sg(POLAR), sg((1.0, -1.0, -1.0)), leg, joints, joints)
    wrench = SignedPermutation.concat(sg(POLAR), sg(PSEUDO))
    teacher = SignedPermutation.concat(
        vectors(link_mirror(spec.foot_links), POLAR), sg((1.0,)), sg(POLAR), sg(QUAT), sg(POLAR), sg(PSEUDO),
        wrench)
    critic = [grid_mirror(*grid_shape), sg((1.0,)), sg(POLAR)] + ([wrench] if critic_sees_wrench else [])
    return {"policy": policy, "teacher": teacher, "critic": SignedPermutation.concat(*critic),
            "history": policy.tile(history), "action": joints}
