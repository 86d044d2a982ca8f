"""Learners: the PPO core (any Gymnasium VectorEnv with Box spaces) and FTSR."""
from .config import NETWORK_PRESETS, PPOConfig
from .ppo import PPO, gae

LEARNERS = ("FTSR", "TaskPPO")   # the names a method (baselines.Method.learner) may give


def learner_class(name: str):
    """The learner class of that name (the fall-recovery learners, in ftsr_bench.learn.ftsr)."""
    if name not in LEARNERS:
        raise ValueError(f"unknown learner {name!r}; valid choices: {', '.join(LEARNERS)}")
    from . import ftsr
    return getattr(ftsr, name)


__all__ = ["PPO", "PPOConfig", "NETWORK_PRESETS", "LEARNERS", "gae", "learner_class"]
