"""Gymnasium registration of the coil environments, and :func:`make`.

Importing :mod:`coil` (or :mod:`coil.envs`) registers every robot of :data:`coil.robots.ROBOTS`
and the MJCF environment, as Gymnasium packages do since 1.0: Gymnasium 1.x loads no plugin
entry points (the ``gymnasium.envs`` group of 0.26-0.29 and ``load_plugin_envs`` are gone), so
a ``pyproject.toml`` entry point would do nothing. A process that never imports coil can name
the module in the id, ``gym.make("coil:coil/Cheetah3-v0")``: Gymnasium imports ``coil`` first. A
spawned worker (``AsyncVectorEnv(context="spawn")``, Stable-Baselines3's ``SubprocVecEnv``)
imports the main script again, so an ``import coil`` at its top registers there as well.
:func:`register_envs` is idempotent and builds no MuJoCo model; :func:`make` calls it too.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym

from coil.robots import MJCF_ENV_ID, ROBOTS, is_body_file, robot_entry
from coil.robots.mjcf import load_body


def env_ids() -> dict[str, str]:
    """Robot name → Gymnasium id, from the robot registry."""
    return {name: entry.env_id for name, entry in ROBOTS.items()}


def register_envs() -> None:
    """Register every coil environment with Gymnasium (a no-op for those already there)."""
    for entry in ROBOTS.values():
        if entry.env_id not in gym.registry:
            gym.register(
                id=entry.env_id, entry_point=entry.env, max_episode_steps=entry.max_episode_steps
            )
    if MJCF_ENV_ID not in gym.registry:
        gym.register(id=MJCF_ENV_ID, entry_point="coil.envs.mjcf:MjcfEnv")


def make(robot: str | os.PathLike, body: str | os.PathLike | None = None, **kwargs: Any) -> gym.Env:
    """``gym.make`` for a robot name (``cheetah3``), a coil env id (``coil/Cheetah3-v0``) or a
    robot given by files: ``make("my.xml", body="my.toml")`` or ``make("my.toml")``.

    Keyword arguments go to ``gym.make`` (``morphology``, ``max_episode_steps``, ...). A body
    file's environment is time-limited by its ``max_episode_steps`` unless one is given.
    """
    register_envs()
    robot = os.fspath(robot)
    if body is None and is_body_file(robot):
        robot, body = None, robot
    if body is not None:
        spec = load_body(body, mjcf=robot)
        kwargs.setdefault("max_episode_steps", spec.max_episode_steps)
        return gym.make(MJCF_ENV_ID, body=spec.body_file, mjcf=spec.mjcf_file, **kwargs)
    if robot in ROBOTS:
        return gym.make(ROBOTS[robot].env_id, **kwargs)
    try:
        return gym.make(robot, **kwargs)
    except gym.error.UnregisteredEnv:  # a misspelt robot: one line listing coil's robots
        robot_entry(robot)
        raise
