"""Parametric MuJoCo bodies and the one robot registry.

:data:`ROBOTS` names every built-in robot with its Gymnasium environment (id, entry point,
episode length) and whether an expert demonstrator can be trained on it; the env ids, the
``coil rollout --robot`` and ``coil expert --body`` choices and the expert bodies all come from
it. A robot defined by an MJCF file and a body file (TOML, see :mod:`coil.robots.mjcf`) needs no
entry: :func:`get_robot` builds it from the paths.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass

from coil.registry import Registry
from coil.robots.base import Limb, MarkerLayout, Robot
from coil.robots.mjcf import MjcfRobot
from coil.robots.morphology import MorphologySpace

MJCF_ENV_ID = "coil/Mjcf-v0"  # the environment of a robot given by MJCF + body file


@dataclass(frozen=True)
class RobotEntry:
    """One built-in robot: its class and its Gymnasium environment.

    Attributes:
        name: the robot's name (``--robot``, ``--body``, provenance).
        robot: ``"module:Class"`` of the :class:`Robot` (imported on use).
        env_id: the Gymnasium id registered by :func:`coil.envs.register_envs`.
        env: ``"module:Class"`` of the environment.
        max_episode_steps: the registration's time limit.
        expert: the task has a running reward a SAC demonstrator can be trained on.
    """

    name: str
    robot: str
    env_id: str
    env: str
    max_episode_steps: int
    expert: bool = False

    def make(self) -> Robot:
        module, cls = self.robot.split(":")
        return getattr(importlib.import_module(module), cls)()


#: Every built-in robot by name (:mod:`coil.registry`: the one style of every registry).
ROBOTS: Registry[RobotEntry] = Registry(
    "robot",
    (
        RobotEntry(
            "cheetah3",
            "coil.robots.cheetah:Cheetah3",
            "coil/Cheetah3-v0",
            "coil.envs.cheetah:Cheetah3Env",
            1000,
            expert=True,
        ),
        RobotEntry(
            "cheetah2",
            "coil.robots.cheetah:Cheetah2",
            "coil/Cheetah2-v0",
            "coil.envs.cheetah:Cheetah2Env",
            1000,
            expert=True,
        ),
        RobotEntry(
            "humanoid",
            "coil.robots.humanoid:Humanoid",
            "coil/Humanoid-v0",
            "coil.envs.humanoid:HumanoidEnv",
            300,
        ),
    ),
)


def robot_entry(name: str) -> RobotEntry:
    """The registry entry of ``name``; the error lists the valid names."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise ValueError(
            f"unknown robot {name!r}; expected one of {sorted(ROBOTS)} or an MJCF file with "
            "a body file (.toml)"
        ) from None


def expert_bodies() -> list[str]:
    """The robots a SAC demonstrator can be trained on (``coil expert --body``)."""
    return [name for name, entry in ROBOTS.items() if entry.expert]


def is_body_file(name: str | os.PathLike) -> bool:
    """Whether ``name`` names a body file (``*.toml``) rather than a registered robot."""
    return os.fspath(name).endswith(".toml")


def get_robot(name: str, body: str | os.PathLike | None = None) -> Robot:
    """A robot by registry name, or from a body file (``body``, or ``name`` itself when it ends
    in ``.toml``) whose MJCF is ``name`` (an ``.xml`` path or ``gymnasium:FILE.xml``) or the one
    the body file names."""
    if body is None and is_body_file(name):
        name, body = None, name
    if body is not None:
        return MjcfRobot.from_files(body, mjcf=name)
    return robot_entry(name).make()


__all__ = [
    "MJCF_ENV_ID",
    "ROBOTS",
    "Limb",
    "MarkerLayout",
    "MorphologySpace",
    "Robot",
    "RobotEntry",
    "expert_bodies",
    "get_robot",
    "is_body_file",
    "robot_entry",
]
