"""One rollout for every consumer: expert recording, the random-policy report, videos.

:func:`rollout` runs a policy for some episodes and yields every visited state (the reset state
first), so a recorder keeps them all, a report summarises them and a video renders them as they
come. :func:`rescale_action` is the one map from SAC's [-1, 1] actions onto an environment's box
(the co-imitation loop's, bit for bit); :class:`UnitActions` applies it as a Gymnasium wrapper.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from coil.envs.registration import make

Policy = Callable[[np.ndarray], np.ndarray]

#: Reset seed of the first evaluation episode (episode ``i`` uses ``EVAL_SEED + i``): a run's
#: evaluations, ``coil evaluate``, videos and the reproduction's scores all start here. Defined
#: with the rollout that seeds episodes, so the CLI names it without importing the training code.
EVAL_SEED = 2_000_003


def rescale_action(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Map an action in [-1, 1] onto the box ``[low, high]`` (the humanoid's is ±0.4)."""
    return low + (action + 1.0) * 0.5 * (high - low)


class UnitActions(gym.ActionWrapper):
    """The agent acts in [-1, 1]ⁿ; the environment receives :func:`rescale_action` of it.

    Gymnasium's ``RescaleAction`` with the training loop's arithmetic, so a rollout through it
    reproduces the loop's episodes exactly.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        box = env.action_space
        self._low, self._high = box.low, box.high
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=box.shape, dtype=box.dtype)

    def action(self, action: np.ndarray) -> np.ndarray:
        return rescale_action(action, self._low, self._high)


def unit_actions(env: gym.Env) -> gym.Env:
    """``env`` acting in [-1, 1]ⁿ: itself when its box already is that, else wrapped."""
    box = env.action_space
    if np.all(box.low == -1.0) and np.all(box.high == 1.0):
        return env
    return UnitActions(env)


@dataclass
class Step:
    """One visited state of a rollout.

    ``t`` counts the steps taken in the episode (0: the reset state, ``action`` None).
    ``diverged``: the simulation went non-finite on this step (its info repeats the last finite
    features, which are not this step's; the episode ends).
    """

    episode: int
    t: int
    obs: np.ndarray
    info: dict[str, Any]
    action: np.ndarray | None = None
    reward: float = 0.0
    terminated: bool = False
    truncated: bool = False

    @property
    def diverged(self) -> bool:
        return bool(self.info.get("diverged"))

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated or self.diverged


def rollout(
    env: gym.Env,
    policy: Policy,
    episodes: int | None = 1,
    seed: int = 0,
    morphology: np.ndarray | None = None,
) -> Iterator[Step]:
    """Run ``policy`` (observation → action in ``env``'s action space) on ``env``.

    Episode ``i`` is reset with seed ``seed + i`` (reproducible), on ``morphology`` when given.
    Yields the reset state, then every step; an episode ends when it terminates, is truncated
    or diverges. ``episodes=None`` goes on until the caller stops iterating.
    """
    for episode in range(episodes) if episodes is not None else itertools.count():
        if morphology is not None:
            env.unwrapped.set_morphology(morphology)
        obs, info = env.reset(seed=seed + episode)
        step = Step(episode, 0, obs, info)
        yield step
        while not step.done:
            action = policy(step.obs)
            obs, reward, terminated, truncated, info = env.step(action)
            step = Step(
                episode, step.t + 1, obs, info, action, float(reward), terminated, truncated
            )
            yield step


def random_rollout_report(
    robot: str | os.PathLike | None,
    steps: int = 200,
    seed: int = 0,
    body: str | None = None,
    morphology: np.ndarray | None = None,
) -> str:
    """Roll out uniform random actions at a random morphology (or at ``morphology``: a body to
    look at, such as a demonstrator's); return a readable report.

    ``robot``: a registered name, or an MJCF file with ``body`` (``None``: the body file's own
    MJCF); see :func:`coil.envs.make`.
    """
    env = make(robot if robot is not None else body, body=body if robot is not None else None)
    base = env.unwrapped
    rng = np.random.default_rng(seed)
    xi = base.robot.space.sample(rng) if morphology is None else morphology
    env.action_space.seed(seed)
    frames, episodes, start = [], 0, time.perf_counter()
    walk = rollout(env, lambda obs: env.action_space.sample(), None, seed, morphology=xi)
    for step in walk:
        if step.diverged:
            raise RuntimeError(f"{base.robot.name} at {base.robot.space.describe(xi)} diverged")
        if step.t == 0:
            episodes += 1
            continue
        frames.append(step.info["features"])
        if len(frames) == steps:
            break
    elapsed = time.perf_counter() - start
    table = np.array(frames)
    lines = [
        f"== {base.robot.name}: {base.robot.space.describe(xi)}",
        f"   {steps} random steps in {episodes} episode(s), {steps / elapsed:.0f} steps/s, "
        f"dt {base.dt:.3f} s",
        f"   {'feature':34s} {'mean':>9s} {'std':>9s} {'min':>9s} {'max':>9s}",
    ]
    for i, name in enumerate(base.feature_names):
        if "/pos_rel/" in name or ("/vel_abs/" in name and name.startswith("torso")):
            col = table[:, i]
            lines.append(
                f"   {name:34s} {col.mean():9.3f} {col.std():9.3f} {col.min():9.3f} "
                f"{col.max():9.3f}"
            )
    return "\n".join(lines)
