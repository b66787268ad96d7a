"""Turn any policy on any coil environment into :class:`Demonstrations`, and states into
features.

:func:`record` keeps, beside every visited state's features, what other tools train from: the
observations the policy saw, its actions, the rewards, and the MuJoCo state (``qpos``/``qvel``).
:func:`features_of_states` computes the features of given states with the environment's own
marker reader, so an imported trajectory (Minari, joint angles) gets the features a recording of
the same states has, bit for bit.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from tqdm.auto import tqdm

import coil.version
from coil.demos.format import Demonstrations
from coil.envs.rollout import Policy, rollout
from coil.markers import refresh_kinematics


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
    state's full feature table is kept (initial state included), and beside it the observations
    (as ``env`` returns them, wrappers included), actions (as ``policy`` gave them), rewards and
    the simulator's ``qpos``/``qvel`` (see :data:`coil.demos.format.RECORDED`); the provenance
    records each episode's return. Episodes whose simulation diverged are an error: a
    demonstration must be physically valid.
    """
    base = env.unwrapped
    runs: list[dict[str, list]] = []
    terminated: list[bool] = []
    # disable=None: tqdm draws only on a terminal (its redraws would pile up in a log file)
    bar = tqdm(total=episodes, desc="recording", disable=None if progress else True, unit="ep")
    for step in rollout(env, policy, episodes, seed):
        if step.diverged:
            raise RuntimeError(
                f"episode {step.episode} diverged (non-finite state) while recording"
            )
        if step.t == 0:
            runs.append({k: [] for k in ("features", "observations", "qpos", "qvel")})
            runs[-1].update(actions=[], rewards=[])
        else:
            runs[-1]["actions"].append(np.asarray(step.action, dtype=np.float64).ravel())
            runs[-1]["rewards"].append(step.reward)
        run = runs[-1]
        run["features"].append(step.info["features"])
        run["observations"].append(np.asarray(step.obs, dtype=np.float64).ravel())
        run["qpos"].append(base.data.qpos.copy())
        run["qvel"].append(base.data.qvel.copy())
        if step.done:
            terminated.append(bool(step.terminated))
            bar.update(1)
    bar.close()
    return _demonstrations(env, runs, terminated, seed, source, extra)


def _demonstrations(
    env: gym.Env,
    runs: list[dict[str, list]],
    terminated: list[bool],
    seed: int,
    source: str,
    extra: dict[str, Any] | None,
) -> Demonstrations:
    """The recorded episodes with their provenance (body, seed, returns, tool version)."""
    base = env.unwrapped
    returns = [sum(run["rewards"], 0.0) for run in runs]  # in step order, as the return is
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
    recorded = {
        key: [np.array(run[key], dtype=np.float64) for run in runs]
        for key in ("observations", "actions", "rewards", "qpos", "qvel")
    }
    episodes = [np.stack(run["features"]) for run in runs]
    return Demonstrations(
        episodes, tuple(base.feature_names), base.dt, provenance, terminated, recorded=recorded
    )


def features_of_states(env: gym.Env, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The full feature table of each state ``(qpos[t], qvel[t])`` of ``env``'s current body.

    The states are set on a scratch ``MjData`` of the environment's model and read through its
    marker reader after :func:`~coil.markers.refresh_kinematics`, exactly as a step's ``info``
    is, so a recorded trajectory's states give back its recorded features. The environment's
    own simulation is left untouched.
    """
    base = env.unwrapped
    model = base.model
    qpos, qvel = np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq or qvel.shape != (len(qpos), model.nv):
        raise ValueError(
            f"states of shapes qpos {qpos.shape}, qvel {qvel.shape}; {base.robot.name} needs "
            f"(T, {model.nq}) and (T, {model.nv})"
        )
    data = mujoco.MjData(model)
    rows = []
    for q, v in zip(qpos, qvel, strict=True):
        data.qpos[:] = q
        data.qvel[:] = v
        refresh_kinematics(model, data)
        rows.append(base.markers.read(data))
    return np.stack(rows)
