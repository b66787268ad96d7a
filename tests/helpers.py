"""Shared helpers for tests that need tiny finished runs (plots, videos, sweeps).

``tiny_config`` and ``EPISODE`` come from ``test_experiment`` so every test's "tiny run" means
the same schedule.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from test_experiment import EPISODE, tiny_config

from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.envs import register_envs
from coil.train.loop import CoImitation

register_envs()  # the coil/... ids used by gym.make below

__all__ = ["EPISODE", "record_gait_demos", "tiny_config", "tiny_run"]


def record_gait_demos(path: Path) -> Path:
    """Demonstrations of a 2-segment cheetah driven by a fixed open-loop gait (3 short
    episodes), the same as ``test_experiment``'s ``demo_file`` fixture."""
    env = gym.make("coil/Cheetah2-v0", max_episode_steps=EPISODE)
    phase = {"t": 0}

    def gait(obs):
        phase["t"] += 1
        return np.sin(0.3 * phase["t"] + np.arange(4))

    record(env, gait, episodes=3, seed=0).save(path)
    return path


def tiny_run(run_dir: Path, method: str, seed: int, demos: Path, steps: int | None = None) -> dict:
    """A finished tiny run of ``method`` in ``run_dir``; returns its summary."""
    config = tiny_config(method) if steps is None else tiny_config(method, steps)
    config = config.replace(seed=seed)
    return CoImitation(config, run_dir, Demonstrations.load(demos), progress=False).run()
