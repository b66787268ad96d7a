"""Turn any policy on any coil environment into :class:`Demonstrations`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import coil
from coil.demos.format import Demonstrations

Policy = Callable[[np.ndarray], np.ndarray]


def record(
    env: gym.Env,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    source: str = "policy",
    extra: dict[str, Any] | None = None,
    progress: bool = False,
) -> Demonstrations:
    """Roll ``policy`` (observation → action) out for ``episodes`` episodes.

    Episode ``i`` is reset with seed ``seed + i``, so a recording is reproducible. Every visited
    state's full feature table is kept (initial state included). Episodes whose simulation
    diverged are an error: a demonstration must be physically valid.
    """
    base = env.unwrapped
    names = tuple(base.feature_names)
    runs, terminated = [], []
    for i in tqdm(range(episodes), desc="recording", disable=not progress, unit="ep"):
        obs, info = env.reset(seed=seed + i)
        frames = [info["features"]]
        done = False
        term = False
        while not done:
            obs, _, term, trunc, info = env.step(policy(obs))
            if info.get("diverged"):
                raise RuntimeError(f"episode {i} diverged (non-finite state) while recording")
            frames.append(info["features"])
            done = term or trunc
        runs.append(np.stack(frames))
        terminated.append(bool(term))
    provenance = {
        "source": source,
        "body": base.robot.name,
        "morphology": base.morphology.tolist(),
        "morphology_names": list(base.robot.space.names),
        "env_id": env.spec.id if env.spec is not None else None,
        "seed": seed,
        "tool_version": coil.__version__,
        **(extra or {}),
    }
    return Demonstrations(runs, names, base.dt, provenance, terminated)
