"""Reinforcement-learning backbone: SAC over ``[obs, ξ]``, a replay with late rewards, a loop."""

from coil.rl.loop import (
    EpisodeEnd,
    EpisodeState,
    TrainStats,
    env_step,
    reset_episode,
    sac_update,
    to_env_action,
    train_sac,
)
from coil.rl.replay import ReplayBuffer, RewardFn
from coil.rl.sac import SAC, SACConfig, UpdateInfo

__all__ = [
    "SAC",
    "EpisodeEnd",
    "EpisodeState",
    "ReplayBuffer",
    "RewardFn",
    "SACConfig",
    "TrainStats",
    "UpdateInfo",
    "env_step",
    "reset_episode",
    "sac_update",
    "to_env_action",
    "train_sac",
]
