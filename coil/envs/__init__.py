"""Gymnasium environments over the parametric robots.

``coil.envs.make("cheetah3", morphology=xi)`` (or ``make("examples/walker/walker.toml")``);
``gymnasium.make("coil/Cheetah3-v0")`` works once :func:`register_envs` has run.
"""

from coil.envs.base import MorphologyEnv
from coil.envs.registration import env_ids, make, register_envs

__all__ = ["MorphologyEnv", "env_ids", "make", "register_envs"]
