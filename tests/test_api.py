"""The Python API as a user meets it: `make_env` and its assist, the Gymnasium id (one env and
the batched one), `load_policy` acting in either simulator."""
import inspect
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ftsr_bench
from ftsr_bench.evaluate import evaluate_checkpoint
from ftsr_bench.metrics import EpisodeMetrics, summarize

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "checkpoints").glob("*.pt"))


def test_make_env_has_a_real_signature_and_says_the_assist_is_on():
    sig = inspect.signature(ftsr_bench.make_env)
    assert {"robot", "backend", "terrain", "num_envs", "seed", "render_mode", "assist"} <= set(sig.parameters)
    assert sig.parameters["assist"].default == "guidance"
    doc = inspect.getdoc(ftsr_bench.make_env)
    assert doc.splitlines()[0].startswith("The fall-recovery task as a Gymnasium `VectorEnv`")
    assert "zero actions float the robot" in doc and 'assist="none"' in doc
    assert "assist" in inspect.signature(ftsr_bench.make_parallel_env).parameters
    # and it does what it says: zero actions lift the robot with the assist, not without
    heights = {}
    for assist in ("guidance", "none"):
        env = ftsr_bench.make_env(num_envs=4, assist=assist, randomize=False, pose="back")
        env.reset(seed=0)
        for _ in range(100):
            _, _, _, _, info = env.step(np.zeros((4, 8)))
        heights[assist] = float(info["height"].mean())
        env.close()
    assert heights["guidance"] > 0.45 > 0.3 > heights["none"], heights


# check_env recommends a [-1, 1] action box; the task's is the paper's clip, [-4, 4]
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
def test_the_registered_id_passes_gymnasium_s_check_env():
    from gymnasium.utils.env_checker import check_env
    assert "ftsr_bench/FallRecovery-v0" in gym.registry
    for kw in ({}, {"assist": "none", "terrain": "slope"}):
        env = gym.make("ftsr_bench/FallRecovery-v0", **kw)
        check_env(env.unwrapped, skip_render_check=True)
        obs, _ = env.reset(seed=3)
        assert obs.shape == (31,) and env.action_space.shape == (8,)
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float) and isinstance(terminated, bool) and "height" in info
        env.close()


def test_make_vec_of_the_id_is_the_batched_env():
    env = gym.make_vec("ftsr_bench/FallRecovery-v0", num_envs=5, vectorization_mode="vector_entry_point",
                       backend="pybullet")
    obs, info = env.reset(seed=1)
    assert obs.shape == (5, 31) and info["groups"]["history"].shape == (5, 155)
    obs, reward, terminated, truncated, info = env.step(np.zeros((5, 8)))
    assert reward.shape == (5,) and terminated.shape == (5,)
    env.close()


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_load_policy_reproduces_eval_on_each_shipped_checkpoint(path):
    """A user's loop (load_policy, its protocol env, act on info["groups"]) gives `ftsr-bench
    eval`'s figures to the digit (the same episodes: the env reset with the evaluation's seed)."""
    policy = ftsr_bench.load_policy(path)
    n, seed = 8, 55
    env = policy.make_env(num_envs=n, seed=seed)
    obs, info = env.reset(seed=seed)
    task = env.task
    m = EpisodeMetrics(n, task.leg_idx, task.spec.success_height, task.spec.fall_height,
                       unactuated_steps=task.unactuated_steps)
    for _ in range(task.max_steps):
        obs, _, _, _, info = env.step(policy.act(info["groups"]))
        s = task.state
        h, q, qd, tau, feet = (info["height"].copy(), s.joint_pos.copy(), s.joint_vel.copy(),
                               s.joint_torque.copy(), s.foot_pos.copy())
        if "final_ids" in info:   # the metrics read the episode's last state, not the reset's
            ids, last = info["final_ids"], info["final_state"]
            h[ids] = info["final_height"]
            q[ids], qd[ids], tau[ids], feet[ids] = (last["joint_pos"], last["joint_vel"],
                                                    last["joint_torque"], last["foot_pos"])
        m.update(h, q, qd, tau, feet)
    env.close()
    ours = summarize(m.result())
    ref = evaluate_checkpoint(path, "mujoco", "flat", n, seed=seed, num_envs=n)
    for k in ("success_rate", "e_feet", "e_smth", "e_engy"):
        assert ours[k] == ref[k], (k, ours[k], ref[k])


def test_a_loaded_policy_acts_in_pybullet_too():
    policy = ftsr_bench.load_policy(ROOT / "checkpoints" / "ftsr_hour_flat_s12.pt")
    assert "iteration 2100" in repr(policy) and policy.task_config.robot == "wheeled_biped"
    env = policy.make_env(backend="pybullet", num_envs=4, pose="back")
    obs, info = env.reset(seed=0)
    for _ in range(250):   # 5 s
        obs, _, _, _, info = env.step(policy.act(info["groups"]))
    assert (info["height"] > 0.6).all(), info["height"]
    env.close()
