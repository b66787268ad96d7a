"""Gymnasium environments over the parametric robots.

``coil.envs.make("cheetah3", morphology=xi)`` (or ``make("examples/walker/walker.toml")``);
importing this package (or :mod:`coil`) registers the ``coil/...`` ids, so
``gymnasium.make("coil/Cheetah3-v0")`` works after ``import coil``.
:class:`MorphologyObservation` appends the body ξ to the observation (a policy over many bodies).
"""

from coil.envs.base import MorphologyEnv
from coil.envs.registration import env_ids, make, register_envs
from coil.envs.wrappers import MorphologyObservation

register_envs()  # the conventional registration on import (see coil.envs.registration)

__all__ = ["MorphologyEnv", "MorphologyObservation", "env_ids", "make", "register_envs"]
