"""The PPO core on a standard Gymnasium MuJoCo task (slow; `make test-slow`)."""
import numpy as np
import pytest


@pytest.mark.slow
@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_ppo_default_config_solves_inverted_pendulum(precision):
    """Budget: 200k env steps (16 envs x 24 steps x 521 iterations); InvertedPendulum-v5
    returns are capped at 1000. Measured: see README ("PPO core on Gymnasium"). The bf16
    update must learn as well as float32."""
    gym = pytest.importorskip("gymnasium")
    from gymnasium.vector import AutoresetMode
    from ftsr_bench.learn import PPO, PPOConfig
    envs = gym.make_vec("InvertedPendulum-v5", num_envs=16, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    ppo = PPO(envs, PPOConfig(teacher_student=False, update_precision=precision), seed=0)
    ppo.learn(200_000)
    assert np.mean(ppo.episode_returns[-50:]) >= 900


def test_ppo_runs_on_a_box_vector_env():
    gym = pytest.importorskip("gymnasium")
    from gymnasium.vector import AutoresetMode
    from ftsr_bench.learn import PPO, PPOConfig
    envs = gym.make_vec("Pendulum-v1", num_envs=4, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    ppo = PPO(envs, PPOConfig(num_steps=16, teacher_student=False), seed=0)
    stats = ppo.iterate()
    assert np.isfinite(stats["loss/value"]) and stats["total_steps"] == 64
    a = ppo.act(envs.reset(seed=0)[0])
    assert a.shape == (4, 1)


def test_ppo_refuses_envs_it_would_learn_wrongly_from():
    """A Discrete space has no bounds to clip to; NEXT_STEP autoreset (Gymnasium's default)
    hands back the reset observation one step after the end, which would be learned as a step."""
    gym = pytest.importorskip("gymnasium")
    from gymnasium.vector import AutoresetMode
    from ftsr_bench.learn import PPO, PPOConfig
    same = {"autoreset_mode": AutoresetMode.SAME_STEP}
    cfg = PPOConfig(num_steps=8, teacher_student=False)
    with pytest.raises(ValueError, match=r"PPO needs Box spaces; the env's action space is Discrete\(2\)"):
        PPO(gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="sync", vector_kwargs=same), cfg)
    with pytest.raises(ValueError, match="SAME_STEP autoreset, got AutoresetMode.NEXT_STEP"):
        PPO(gym.make_vec("Pendulum-v1", num_envs=2, vectorization_mode="sync"), cfg)
    ppo = PPO(gym.make_vec("Pendulum-v1", num_envs=2, vectorization_mode="sync", vector_kwargs=same), cfg)
    assert ppo.act(np.zeros((1, 3))).shape == (1, 1)     # act takes any batch, not only num_envs rows
    assert ppo.act(np.zeros((5, 3))).shape == (5, 1)
    with pytest.raises(ValueError, match=r"observations of shape \(2, 7\); valid: \(batch, 3\)"):
        ppo.act(np.zeros((2, 7)))
    with pytest.raises(ValueError, match="total_env_steps -5 is not valid"):
        ppo.learn(-5)
