"""Left-right mirror symmetry: the maps of `symmetry.py` / `FallRecoveryTask.mirror_maps`
against the simulator, and the learner's symmetry augmentation."""
import dataclasses

import numpy as np
import pytest
import torch

from ftsr_bench.config import TaskConfig
from ftsr_bench.symmetry import QUAT, SignedPermutation, grid_mirror, joint_mirror
from ftsr_bench.task import FallRecoveryTask
from robots.spec import urdf_joint_limits

M = np.array([1.0, -1.0, 1.0])


def test_maps_are_involutions_of_the_right_size():
    task = FallRecoveryTask(TaskConfig(num_envs=2, randomize=False))
    maps = task.mirror_maps()
    x = np.random.default_rng(0).normal(size=(3, 400))
    for name, m in maps.items():
        v = x[:, :len(m)]
        np.testing.assert_array_equal(m(m(v)), v, err_msg=name)
        assert not np.array_equal(m(v), v), name
    # the wheeled biped: hips (axis x) change sign, femur / tibia / wheel (axis y) do not
    a = maps["action"]
    assert a.perm.tolist() == [4, 5, 6, 7, 0, 1, 2, 3]
    assert a.sign.tolist() == [-1, 1, 1, 1, -1, 1, 1, 1]
    with pytest.raises(ValueError, match="signed permutation"):
        SignedPermutation(np.array([0, 0]), np.ones(2))


def test_grid_and_joint_rules():
    g = grid_mirror(3, 5)            # point (ix, iy) <- (ix, 4 - iy)
    assert g.perm[:5].tolist() == [4, 3, 2, 1, 0] and g.perm[5] == 9
    j = joint_mirror(["waist_yaw_joint", "left_hip_roll_joint", "right_hip_roll_joint", "left_knee_joint",
                      "right_knee_joint"])
    assert j.perm.tolist() == [0, 2, 1, 4, 3] and j.sign.tolist() == [-1, -1, -1, 1, 1]


def _mirror_state(task, src, dst):
    """Set env `dst` to the mirror image of env `src` (about the x-z plane through its spawn)."""
    s = task.state
    m = task.mirror_maps()["action"]
    pos = task.spawn[dst] + (s.base_pos[src] - task.spawn[src]) * M
    quat = s.base_quat[src] * np.array(QUAT)
    lin = s.base_lin_vel[src] * M
    ang = s.base_ang_vel[src] * -M
    task.backend.reset(np.array([dst]), pos[None], quat[None], m(s.joint_pos[src])[None], lin[None], ang[None],
                       m(s.joint_vel[src])[None])


# G1: 3 steps; its left and right meshes are not exact mirror images (mesh collision), and the
# runs part by 0.0025 in a scaled angular velocity at the 4th step
@pytest.mark.parametrize("robot,pose,steps", [("wheeled_biped", "back", 15), ("wheeled_biped", "left", 15),
                                              ("g1_23dof", "back", 3)])
def test_mirrored_start_and_actions_give_mirrored_observations_and_equal_rewards(robot, pose, steps):
    """Env 1 starts as env 0's mirror image and is stepped with the mirrored actions; with the
    assist on (s = 1) every observation group of env 1 is the mirror of env 0's and the rewards
    and costs agree, for 15 policy steps (0.3 s) of contact-rich motion on the ground."""
    cfg = TaskConfig(robot=robot, num_envs=2, randomize=False, pose=pose, episode_s=10.0)
    task = FallRecoveryTask(cfg)
    maps = task.mirror_maps()
    rng = np.random.default_rng(3)
    # an asymmetric start: env 0's joints and velocities perturbed, env 1 its mirror
    s = task.state
    q = s.joint_pos[0] + rng.uniform(-0.3, 0.3, task.J)
    lo, hi = urdf_joint_limits(task.spec)
    q = np.clip(q, lo + 0.05, hi - 0.05)
    task.backend.reset(np.array([0]), s.base_pos[:1], s.base_quat[:1], q[None], rng.normal(0, 0.3, (1, 3)),
                       rng.normal(0, 0.5, (1, 3)), rng.normal(0, 1.0, (1, task.J)))
    task.state = task.backend.state()
    _mirror_state(task, 0, 1)
    task.state = task.backend.state()
    task._refresh_derived()
    task.t[:] = task.unactuated_steps + 1
    task.history[:] = 0.0                 # the history restarts from the states just set
    task.history[:, -1] = task._observe(np.arange(2))["policy"]
    task.commands[0] = (0.3, 0.2, 0.4)
    task.commands[1] = task.commands[0] * np.array([1.0, -1.0, -1.0])
    for k in range(steps):
        a0 = rng.uniform(-1.5, 1.5, task.J)
        obs, reward, term, trunc, info = task.step(np.stack([a0, maps["action"](a0)]))
        for g in ("policy", "teacher", "critic", "history"):
            np.testing.assert_allclose(obs[g][1], maps[g](obs[g][0]), atol=2e-3, rtol=1e-3,
                                       err_msg=f"{g} at step {k}")
        np.testing.assert_allclose(reward[1], reward[0], rtol=1e-3, atol=1e-5)
        np.testing.assert_allclose(info["costs"][1], info["costs"][0], rtol=1e-3, atol=1e-6)
    assert np.abs(task.force[0]).max() > 1.0         # the assist acted (and mirrored with the rest)
    assert np.abs(obs["policy"][0] - maps["policy"](obs["policy"][0])).max() > 0.1   # not trivially symmetric


def _learner(symmetry, seed=0, num_envs=16, **kw):
    import baselines
    from ftsr_bench.train import build, configs_for
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", num_envs, 10, seed)
    ppo_cfg = dataclasses.replace(ppo_cfg, num_steps=16, symmetry=symmetry, **kw)
    return build(m, task_cfg, ppo_cfg, seed)


def _asymmetry(learner, obs, mirrored):
    """Mean |mu(mirror o) - mirror mu(o)| of the actor and |V(mirror o) - V(o)| of the critics
    over fixed inputs; `mirrored(key, x)` is an augmenting learner's map."""
    obs_m = {k: mirrored(k, v) if k != "is_student" else v for k, v in obs.items()}
    with torch.no_grad():
        mu, _, v = learner.policy(obs)
        mu_m, _, v_m = learner.policy(obs_m)
    return float((mu_m - mirrored("action", mu)).abs().mean()), float((v_m - v).abs().mean())


def test_augmentation_makes_the_learner_mirror_symmetric_and_doubles_the_update():
    """Same seed, same start; ten iterations each. On the states of each learner's first
    rollout, the augmented critics (which regress the same return on a state and on its mirror
    image) and actor (whose changes follow the mirrored samples too) end far closer to
    mirror-invariant / -equivariant than the plain ones. Measured: critic 0.11 vs 0.45, actor
    0.21 vs 0.35. The augmented update saw twice the samples (E_s's regression included)."""
    # a fixed learning rate: on 256-sample rollouts the KL rule sits at its 1e-5 floor
    _, aug = _learner("augment", adaptive_lr=False, learning_rate=1e-3)
    _, plain = _learner("none", adaptive_lr=False, learning_rate=1e-3)
    assert plain.mirror is None
    seen = {}
    orig = aug.update_student
    aug.update_student = lambda obs: seen.setdefault("rows", obs["policy"].shape[0]) and orig(obs)
    out = {}
    for name, learner in (("aug", aug), ("plain", plain)):
        b = learner.collect()
        states = {k: v.reshape(-1, *v.shape[2:]) for k, v in b["obs"].items()}
        for _ in range(10):
            learner.iterate()
        out[name] = _asymmetry(learner, states, aug.mirrored)
    assert seen["rows"] == 2 * 16 * 16
    (a_mu, a_v), (p_mu, p_v) = out["aug"], out["plain"]
    assert a_v < 0.5 * p_v, out
    assert a_mu < 0.8 * p_mu, out


def test_augment_needs_an_env_with_mirror_maps_and_a_valid_name():
    import gymnasium as gym
    from ftsr_bench.learn.config import PPOConfig
    from ftsr_bench.learn.ppo import PPO
    env = gym.vector.SyncVectorEnv([lambda: gym.make("Pendulum-v1")],
                                   autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    with pytest.raises(ValueError, match="mirror_maps"):
        PPO(env, PPOConfig(teacher_student=False, symmetry="augment"))
    with pytest.raises(ValueError, match="symmetry"):
        PPOConfig(symmetry="mirror")
