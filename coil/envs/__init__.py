"""Gymnasium environments over the parametric robots.

``gymnasium.make("coil/Cheetah3-v0", morphology=xi)`` after ``import coil``.
"""

from coil.envs.base import MorphologyEnv
from coil.envs.registration import ENVS, register_envs

register_envs()

__all__ = ["ENVS", "MorphologyEnv", "register_envs"]
