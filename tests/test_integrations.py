"""The adapters for rsl_rl and Stable-Baselines3 (optional extras, installed by `make test`):
each library's own checker and trainer run on the task."""
import gymnasium as gym
import numpy as np
import pytest

import ftsr_bench  # noqa: F401  (registers the id)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_sb3_check_env_passes_on_the_registered_id():
    from stable_baselines3.common.env_checker import check_env
    check_env(gym.make("ftsr_bench/FallRecovery-v0").unwrapped)
    check_env(gym.make("ftsr_bench/FallRecovery-v0", backend="pybullet", assist="none").unwrapped)


def test_sb3_ppo_trains_on_the_batched_env():
    from stable_baselines3 import PPO

    from ftsr_bench.integrations.sb3 import SB3VecEnv
    env = SB3VecEnv(num_envs=8, terrain="flat", episode_s=1.0)   # 50 steps: resets inside the rollouts
    obs = env.reset()
    assert obs.shape == (8, 31)
    env.step_async(np.zeros((8, 8)))
    done_seen = False
    for _ in range(60):
        obs, reward, dones, infos = env.step(np.zeros((8, 8)))
        for i in np.flatnonzero(dones):
            assert infos[i]["terminal_observation"].shape == (31,) and infos[i]["TimeLimit.truncated"]
            done_seen = True
    assert done_seen and reward.dtype == np.float32
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=64, n_epochs=1, verbose=0, device="cpu", seed=0)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(256)
    assert model.num_timesteps == 256
    assert any(not np.allclose(b.numpy(), p.detach().numpy()) for b, p in zip(before, model.policy.parameters()))
    env.close()


def test_rsl_rl_on_policy_runner_trains_with_the_privileged_critic(tmp_path):
    import torch
    from rsl_rl.runners import OnPolicyRunner

    from ftsr_bench.integrations.rsl_rl import RslRlVecEnv, train_cfg
    env = RslRlVecEnv(num_envs=8, terrain="flat", episode_s=1.0)
    obs = env.get_observations()
    t = env.task
    assert obs["policy"].shape == (8, t.obs_dim)
    assert obs["critic"].shape == (8, t.obs_dim + t.teacher_dim + t.critic_dim)   # the privileged state
    finals = []
    for _ in range(60):   # an episode ends: its last observation groups come in extras
        _, _, dones, extras = env.step(torch.zeros(8, env.num_actions))
        if dones.any():
            assert extras["final_obs"]["critic"].shape == obs["critic"].shape and extras["time_outs"][dones].all()
            finals.append(int(dones.sum()))
    assert finals
    runner = OnPolicyRunner(env, train_cfg(num_steps_per_env=8), log_dir=str(tmp_path), device="cpu")
    before = [p.detach().clone() for p in runner.alg.actor.parameters()]
    runner.learn(num_learning_iterations=3)
    assert runner.current_learning_iteration == 2
    assert any(not np.allclose(b.numpy(), p.detach().numpy()) for b, p in zip(before, runner.alg.actor.parameters()))
    env.env.close()
