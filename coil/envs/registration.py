"""Gymnasium registration of the coil environments (cheap: imports nothing heavy)."""

from __future__ import annotations

import gymnasium as gym

ENVS = {
    "coil/Cheetah3-v0": ("coil.envs.cheetah:Cheetah3Env", 1000),
    "coil/Cheetah2-v0": ("coil.envs.cheetah:Cheetah2Env", 1000),
    "coil/Humanoid-v0": ("coil.envs.humanoid:HumanoidEnv", 300),
}


def register_envs() -> None:
    """Register every coil environment once (``import coil`` does it)."""
    for env_id, (entry_point, max_steps) in ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)
