"""Environment steps per second with markers, beside Gymnasium's own models, same run.

Also the time to apply a new morphology (rebuild from MjSpec + compile + mass rule + reset).
Targets (foundation issue): ≥ 0.7 × Gymnasium's steps/s with markers; ≤ 10 ms per change.

    python benchmarks/env_step.py [--steps 20000]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np

from coil.envs.registration import register_envs

register_envs()  # the coil/... Gymnasium ids
PAIRS = [
    ("coil/Cheetah3-v0", "HalfCheetah-v5"),
    ("coil/Cheetah2-v0", "HalfCheetah-v5"),
    ("coil/Humanoid-v0", "Humanoid-v5"),
]


def steps_per_second(env_id: str, steps: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(
        env.action_space.low, env.action_space.high, size=(steps, *env.action_space.shape)
    )
    start = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def morphology_change_ms(env_id: str, repeats: int = 50, seed: int = 0) -> float:
    env = gym.make(env_id)
    base = env.unwrapped
    rng = np.random.default_rng(seed)
    xis = [base.robot.space.sample(rng) for _ in range(repeats)]
    env.reset(seed=seed)
    start = time.perf_counter()
    for xi in xis:
        base.set_morphology(xi)
        env.reset()
    return 1000 * (time.perf_counter() - start) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=10000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    figures: dict[str, float] = {"bench": "env_step"}
    print(
        f"{'env':20s} {'steps/s':>9s} {'reference':>16s} {'ref steps/s':>11s} {'ratio':>6s} "
        f"{'morph ms':>8s}"
    )
    for ours, ref in PAIRS:
        if ours not in gym.registry:
            continue
        try:
            gym.make(ours)
        except ModuleNotFoundError:
            print(f"{ours:20s} (not built yet)")
            continue
        # Alternate the two, best of three rounds each: other load on the machine hits both.
        ours_sps = ref_sps = 0.0
        for _ in range(args.rounds):
            ours_sps = max(ours_sps, steps_per_second(ours, args.steps))
            ref_sps = max(ref_sps, steps_per_second(ref, args.steps))
        ms = morphology_change_ms(ours)
        ratio = ours_sps / ref_sps
        print(f"{ours:20s} {ours_sps:9.0f} {ref:>16s} {ref_sps:11.0f} {ratio:6.2f} {ms:8.2f}")
        key = ours.split("/")[1].split("-")[0].lower()
        figures.update(
            {
                f"{key}_steps_per_s": round(ours_sps, 1),
                f"{key}_reference_steps_per_s": round(ref_sps, 1),
                f"{key}_ratio": round(ratio, 3),
                f"{key}_morphology_change_ms": round(ms, 3),
            }
        )
    figures["load_avg_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
