"""Reinforcement-learning backbone: SAC over ``[obs, ξ]`` and a replay with late rewards.

The loops that drive them are in :mod:`coil.train`: the co-imitation loop, and expert
training (plain SAC on an environment's own reward).
"""

from coil.rl.replay import ReplayBuffer, RewardFn
from coil.rl.sac import SAC, SACConfig, UpdateInfo

__all__ = ["SAC", "ReplayBuffer", "RewardFn", "SACConfig", "UpdateInfo"]
