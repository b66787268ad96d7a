"""Parametric MuJoCo bodies. ``get_robot(name)`` returns one by name."""

from coil.robots.base import Limb, MarkerLayout, Robot
from coil.robots.cheetah import Cheetah2, Cheetah3
from coil.robots.humanoid import Humanoid
from coil.robots.morphology import MorphologySpace

ROBOTS: dict[str, type[Robot]] = {"cheetah3": Cheetah3, "cheetah2": Cheetah2, "humanoid": Humanoid}


def get_robot(name: str) -> Robot:
    """Instantiate the robot called ``name``; the error lists the valid names."""
    try:
        return ROBOTS[name]()
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; expected one of {sorted(ROBOTS)}") from None


__all__ = ["ROBOTS", "Limb", "MarkerLayout", "MorphologySpace", "Robot", "get_robot"]
