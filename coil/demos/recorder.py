"""Turn any policy on any coil environment into :class:`Demonstrations`."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import coil.version
from coil.demos.format import Demonstrations
from coil.envs.rollout import Policy, rollout


def record(
    env: gym.Env,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    source: str = "policy",
    extra: dict[str, Any] | None = None,
    progress: bool = False,
) -> Demonstrations:
    """Roll ``policy`` (observation → action in ``env``'s action space) out for ``episodes``.

    Episode ``i`` is reset with seed ``seed + i``, so a recording is reproducible. Every visited
    state's full feature table is kept (initial state included); the provenance records each
    episode's return. Episodes whose simulation diverged are an error: a demonstration must be
    physically valid.
    """
    base = env.unwrapped
    runs: list[list[np.ndarray]] = []
    terminated: list[bool] = []
    returns: list[float] = []
    bar = tqdm(total=episodes, desc="recording", disable=not progress, unit="ep")
    for step in rollout(env, policy, episodes, seed):
        if step.diverged:
            raise RuntimeError(
                f"episode {step.episode} diverged (non-finite state) while recording"
            )
        if step.t == 0:
            runs.append([])
            returns.append(0.0)
        runs[-1].append(step.info["features"])
        returns[-1] += step.reward
        if step.done:
            terminated.append(bool(step.terminated))
            bar.update(1)
    bar.close()
    provenance = {
        "source": source,
        "body": base.robot.name,
        "morphology": base.morphology.tolist(),
        "morphology_names": list(base.robot.space.names),
        "env_id": env.spec.id if env.spec is not None else None,
        "seed": seed,
        "tool_version": coil.version.__version__,
        "episode_returns": [round(r, 2) for r in returns],
        # a robot given by files: what rebuilds its environment
        **(
            {"body_file": base.body_file, "mjcf_file": base.mjcf_file}
            if hasattr(base, "body_file")
            else {}
        ),
        **(extra or {}),
    }
    return Demonstrations([np.stack(r) for r in runs], tuple(base.feature_names), base.dt,
                          provenance, terminated)  # fmt: skip
