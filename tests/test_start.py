"""Episode starts: no body begins inside the floor, and the default bodies keep Gymnasium's start.

Without the lift, half of the cheetah3 box starts with a geom more than 2 cm in the floor (0.46 m
at worst) and the contact solver throws those bodies up to 1.25 m in the first 30 steps.
"""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import coil.envs as envs
from coil.envs.base import FLOOR_TOLERANCE, floor_penetration, root_height_dof

WALKER = Path(__file__).resolve().parents[1] / "examples" / "walker" / "walker.toml"
ROBOTS = ["cheetah3", "cheetah2", "humanoid", str(WALKER)]


def _start_and_rise(env, xi, seed: int, steps: int = 30) -> tuple[float, float]:
    """Deepest geom in the floor at the start, and how far the root rises under zero actions."""
    env.reset(seed=seed, options={"morphology": xi})
    depth = floor_penetration(env.model, env.data)
    dof = root_height_dof(env.model)
    start = highest = float(env.data.qpos[dof])
    zeros = np.zeros(env.action_space.shape)
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(zeros)
        highest = max(highest, float(env.data.qpos[dof]))
        if terminated or truncated:
            break
    return depth, highest - start


@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: Path(r).stem)
def test_random_bodies_start_on_the_floor_not_in_it(robot):
    env = envs.make(robot).unwrapped
    rng = np.random.default_rng(11)
    worst_depth = worst_rise = 0.0
    for i in range(200):
        depth, rise = _start_and_rise(env, env.robot.space.sample(rng), seed=i)
        worst_depth, worst_rise = max(worst_depth, depth), max(worst_rise, rise)
    assert worst_depth <= 0.02, f"a geom starts {worst_depth:.3f} m inside the floor"
    assert worst_rise <= 0.02, f"a body is thrown {worst_rise:.3f} m up"


def test_default_cheetah_keeps_gymnasium_start_where_it_is_clear_of_the_floor():
    """HalfCheetah-v5's reset noise moves the root ±0.1 m, so some of its own starts (at rootz
    near −0.1) are deeper in the floor than the tolerance; only those are lifted."""
    ours, ref = gym.make("coil/Cheetah3-v0"), gym.make("HalfCheetah-v5")
    kept = lifted = 0
    for seed in range(60):
        o1, _ = ours.reset(seed=seed)
        o2, _ = ref.reset(seed=seed)
        depth = floor_penetration(ref.unwrapped.model, ref.unwrapped.data)
        if depth <= FLOOR_TOLERANCE:
            np.testing.assert_array_equal(o1, o2)
            kept += 1
        else:
            assert o1[0] == pytest.approx(o2[0] + depth)  # rootz raised by the depth
            np.testing.assert_array_equal(o1[1:], o2[1:])
            assert floor_penetration(ours.unwrapped.model, ours.unwrapped.data) < 1e-9
            lifted += 1
    assert kept >= 45 and lifted >= 1  # both cases seen


def test_two_segment_default_never_lifted():
    """cheetah2 (shorter legs) starts above the floor under any reset noise: demonstrations
    recorded on it are unchanged."""
    env = envs.make("cheetah2").unwrapped
    for seed in range(200):
        env.reset(seed=seed)
        assert floor_penetration(env.model, env.data) == 0.0


def test_shipped_cheetah3_demonstration_starts_are_not_lifted():
    """The shipped cheetah3 demonstrations were recorded from reset seeds 0-9 (provenance seed
    0): all of those starts are Gymnasium's, so the recording is reproducible as it was."""
    ours, ref = gym.make("coil/Cheetah3-v0"), gym.make("HalfCheetah-v5")
    for seed in range(10):
        np.testing.assert_array_equal(ours.reset(seed=seed)[0], ref.reset(seed=seed)[0])
