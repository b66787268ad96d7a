"""A random-policy rollout with a printed marker table (``coil rollout``)."""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import coil  # noqa: F401  (registers the environments)

ENV_IDS = {
    "cheetah3": "coil/Cheetah3-v0",
    "cheetah2": "coil/Cheetah2-v0",
    "humanoid": "coil/Humanoid-v0",
}


def random_rollout_report(robot: str, steps: int = 200, seed: int = 0) -> str:
    """Roll out uniform random actions at a random morphology; return a readable report."""
    if robot not in ENV_IDS:
        raise ValueError(f"unknown robot {robot!r}; expected one of {sorted(ENV_IDS)}")
    env = gym.make(ENV_IDS[robot])
    base = env.unwrapped
    rng = np.random.default_rng(seed)
    xi = base.robot.space.sample(rng)
    base.set_morphology(xi)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    frames, episodes, start = [], 1, time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, info = env.step(env.action_space.sample())
        if info.get("diverged"):
            raise RuntimeError(f"{robot} at {base.robot.space.describe(xi)} diverged")
        frames.append(info["features"])
        if term or trunc:
            env.reset()
            episodes += 1
    elapsed = time.perf_counter() - start
    table = np.array(frames)
    names = base.feature_names
    lines = [
        f"== {robot}: {base.robot.space.describe(xi)}",
        f"   {steps} random steps in {episodes} episode(s), {steps / elapsed:.0f} steps/s, "
        f"dt {base.dt:.3f} s",
        f"   {'feature':34s} {'mean':>9s} {'std':>9s} {'min':>9s} {'max':>9s}",
    ]
    for i, name in enumerate(names):
        if "/pos_rel/" in name or ("/vel_abs/" in name and name.startswith("torso")):
            col = table[:, i]
            lines.append(
                f"   {name:34s} {col.mean():9.3f} {col.std():9.3f} {col.min():9.3f} "
                f"{col.max():9.3f}"
            )
    return "\n".join(lines)
