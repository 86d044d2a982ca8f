"""Learners: the PPO core (any Gymnasium VectorEnv with Box spaces) and FTSR."""
from .config import NETWORK_PRESETS, PPOConfig
from .ppo import PPO, gae

__all__ = ["PPO", "PPOConfig", "NETWORK_PRESETS", "gae"]
