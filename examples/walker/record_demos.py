"""Demonstrations for the walker example: a stepping gait on a long-legged walker.

The demonstrator is the same family as the imitator (Gymnasium's Walker2d-v5 model through
``walker.toml``) with every leg segment 1.3x as long. Its policy is a fixed, hand-written one:
sinusoidal hip and knee targets (the legs in antiphase) tracked by a PD law, with the ankles
leaning against the torso's pitch, so it steps without falling. No learning, seconds to run:

    python examples/walker/record_demos.py -o walker_demos.npz
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

from coil.demos.recorder import record
from coil.envs import make

BODY = Path(__file__).with_name("walker.toml")
LONG_LEGS = (0.585, 0.65, 0.26, 0.585, 0.65, 0.26)  # 1.3x thigh, leg and foot of each side


def stepping_gait(
    env: gym.Env, amplitude: float = 0.5, frequency: float = 1.0, ankle_gain: float = -0.7
) -> Callable[[np.ndarray], np.ndarray]:
    """A PD law tracking antiphase sinusoidal hip/knee targets (rad); reads the simulator's
    time and joint state, so it needs no observation layout."""
    base = env.unwrapped

    def policy(obs: np.ndarray) -> np.ndarray:
        phase = 2 * np.pi * frequency * base.data.time
        q, qd = base.data.qpos[3:9], base.data.qvel[3:9]
        lean = base.data.qpos[2] + 0.2 * base.data.qvel[2]
        s, c = np.sin(phase), np.cos(phase)
        half = amplitude / 2
        target = np.array(
            [-half * (1 + s), -half * (1 + c), 0.0, -half * (1 - s), -half * (1 - c), 0.0]
        )
        target[[2, 5]] += ankle_gain * lean
        return np.clip(2.0 * (target - q) - 0.1 * qd, -1.0, 1.0)

    return policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default="walker_demos.npz")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--steps", type=int, default=300, help="steps per episode")
    args = parser.parse_args()
    env = make(BODY, morphology=LONG_LEGS, max_episode_steps=args.steps)
    demos = record(env, stepping_gait(env), args.episodes, seed=0, source="stepping-gait")
    demos.save(args.output)
    lengths = [len(e) - 1 for e in demos.episodes]
    print(f"wrote {args.output}: {len(demos)} episodes, steps {lengths}, body {LONG_LEGS}")


if __name__ == "__main__":
    main()
