"""A distance that does not reward falling (issue 26).

On a terminating task the plain distance scores an episode on the frames it lived: a robot
that falls at step 20 near its start pose (close to the demonstrations' average pose) beat one
that stays up (Hopper: 0.12 against 0.55). :class:`coil.metrics.EarlyEnd` pads an episode that
ends early to the step limit with the absorbing state, at the largest cost any frame can have.
Checked here on hopper-like features built directly (4 markers in the sagittal plane), on
Hopper-v5 (``examples/hopper/hopper.toml``) and the walker example through the real evaluation
path (a policy that stays up against one that falls), and on which tasks the rule applies to.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import ot
import pytest

from coil.config import RunConfig
from coil.demos.recorder import record
from coil.envs import make
from coil.metrics import (
    PLAIN_RULE,
    EarlyEnd,
    absorbing_cost,
    episode_distances,
    wasserstein,
)
from coil.metrics.background import EpisodeDistances
from coil.tasks import body_task_name
from coil.train.problem import Problem

LIMIT = 300  # steps: an episode has LIMIT + 1 frames
MARKERS = 4  # hopper: thigh, leg, foot, toe
EARLY = EarlyEnd(LIMIT + 1, absorbing_cost(MARKERS))


def _pose(angles: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """``pos_norm`` (x, z) of each marker from its angle to the vertical: within the unit disc."""
    return np.concatenate([reach * np.sin(angles), -reach * np.cos(angles)], axis=-1)


def _gait(steps: int, amplitude: float, phase: float, seed: int) -> np.ndarray:
    """Frames of a periodic swing about the start pose (small noise), ``(steps + 1, 8)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps + 1)[:, None] * 0.05
    base = np.array([0.1, -0.2, 0.3, 0.5])
    angles = base + amplitude * np.sin(2 * np.pi * t + phase + np.arange(MARKERS))
    angles = angles + rng.normal(0, 0.01, angles.shape)
    return _pose(angles, np.array([0.95, 0.9, 0.85, 0.8]))


@pytest.fixture(scope="module")
def hopper_like() -> dict[str, object]:
    """Demonstrations (3 episodes that stay up), an imitator that falls at step 20 near the
    start pose, and one that stays up with a wider, shifted swing."""
    demos = [_gait(LIMIT, 0.4, 0.0, seed) for seed in range(3)]
    fall = _gait(20, 0.05, 0.0, 10)  # barely moved from the start pose, then fell
    up = _gait(LIMIT, 0.9, 1.0, 11)  # keeps going, moves, but not quite like them
    return {"demos": demos, "fall": fall, "up": up}


def test_falling_at_step_20_no_longer_beats_staying_up(hopper_like):
    demos, fall, up = hopper_like["demos"], hopper_like["fall"], hopper_like["up"]
    plain = episode_distances([fall, up], demos)
    assert plain[0] < 0.8 * plain[1]  # the exposure: the plain distance rewards the fall
    padded = episode_distances([fall, up], demos, early_end=EARLY)
    assert padded[1] == plain[1]  # a whole episode is scored as before
    assert padded[0] > 3 * padded[1]
    assert padded[0] >= EARLY.cost * (LIMIT - 20) / (LIMIT + 1)  # the fall's own price


@pytest.mark.parametrize("seed", range(4))
def test_living_longer_never_raises_the_distance(hopper_like, seed):
    """Replacing absorbing frames by any frames a body could live (anywhere in the unit
    discs, near or far from the demonstrations) never raises the padded distance."""
    rng = np.random.default_rng(seed)
    demos = hopper_like["demos"]
    lived = _gait(LIMIT, 0.6, rng.uniform(0, 6), 100 + seed)
    cut = int(rng.integers(5, 200))
    far = _pose(rng.uniform(-np.pi, np.pi, (LIMIT + 1, MARKERS)), rng.uniform(0, 1, MARKERS))
    for continuation in (lived, far):
        longer = np.concatenate([lived[: cut + 1], continuation[cut + 1 : cut + 80]])
        d = episode_distances([lived[: cut + 1], longer, lived], demos, early_end=EARLY)
        assert d[0] >= d[1] - 1e-12
        if continuation is lived:  # longer is a prefix of lived
            assert d[1] >= d[2] - 1e-12


def test_the_absorbing_state_is_rows_at_a_constant_cost():
    """The padded solve is the plain solve with the missing frames as explicit rows that cost
    ``cost`` to every demonstration frame; a lived part matching the demonstrations exactly
    leaves the fall's price alone."""
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1, 1, (15, 3)), rng.uniform(-1, 1, (40, 3))
    m = np.vstack([ot.dist(a, b, metric="euclidean"), np.full((25, 40), 7.0)])
    explicit = ot.emd2(np.full(40, 1 / 40), np.full(40, 1 / 40), m)
    got = wasserstein(a, b, absorbed=25, absorbing_cost=7.0)
    assert got == pytest.approx(explicit, abs=1e-12)
    demo = _gait(LIMIT, 0.4, 0.0, 0)
    assert episode_distances([demo[:21]], [demo], early_end=EARLY)[0] == pytest.approx(
        EARLY.cost * (LIMIT - 20) / (LIMIT + 1), abs=1e-12
    )
    # a cost below a frame's own is raised to it, so no lived frame is dearer than falling
    assert wasserstein(a, b + 5, absorbed=5, absorbing_cost=0.0) >= wasserstein(a, b + 5)


def test_absorbing_cost_is_the_diameter_of_the_compared_markers():
    assert absorbing_cost(4) == 4.0 and absorbing_cost(9) == 6.0
    assert absorbing_cost(9, "sqeuclidean") == 36.0
    with pytest.raises(ValueError, match="at least one marker"):
        absorbing_cost(0)
    assert EarlyEnd(301, 6.0).missing(21) == 280 and EarlyEnd(301, 6.0).missing(301) == 0


@pytest.mark.parametrize("task", ["humanoid-walk", "humanoid-jog", "humanoid-soccer"])
def test_the_humanoid_tasks_pad_and_the_cheetah_does_not(task):
    problem = Problem(RunConfig().with_overrides({"task": task}))
    assert problem.markers == 9  # two legs and arms of two markers each, and the head
    assert problem.early_end() == EarlyEnd(301, 6.0)
    assert problem.early_end("sqeuclidean") == EarlyEnd(301, 36.0)
    assert "301 frames" in problem.distance_rule()
    cheetah = Problem(RunConfig())
    assert cheetah.early_end() is None and cheetah.distance_rule() == PLAIN_RULE


def _hopper_swing(env, amplitude: float, hz: float, offset=(0.0, 0.0, 0.0)):
    """A PD law on Hopper's thigh, leg and foot tracking a swing about the start pose (plus
    ``offset``, rad); reads the simulator's time and joints, so it needs no observation layout
    (and serves as ``act(obs, xi)`` too)."""
    base = env.unwrapped
    start, shape = base.init_qpos[3:6] + np.asarray(offset), np.array([1.0, -1.0, 0.5])

    def policy(obs: np.ndarray, xi: np.ndarray | None = None) -> np.ndarray:
        target = start + amplitude * np.sin(2 * np.pi * hz * base.data.time) * shape
        return np.clip(5 * (target - base.data.qpos[3:6]) - 0.1 * base.data.qvel[3:6], -1, 1)

    return policy


def test_on_hopper_a_fall_at_step_16_no_longer_beats_staying_up():
    """Hopper-v5 (``examples/hopper/hopper.toml``) through ``Problem.evaluate``: demonstrations
    swing gently about the start pose; an imitator that swings hard falls at step 16 having
    barely left that pose, one that stays up swings about a shifted pose."""
    body = Path(__file__).resolve().parents[1] / "examples/hopper/hopper.toml"
    env = make(body, max_episode_steps=100)
    demos = record(env, _hopper_swing(env, 0.1, 1.0), 3, seed=0, source="gentle swing")
    config = RunConfig().with_overrides(
        {"task": body_task_name(body), "method": "sail", "schedule.max_episode_steps": 100}
    )
    problem = Problem(config, demos)
    assert problem.early_end() == EarlyEnd(101, 2 * math.sqrt(3))  # thigh, leg, foot markers
    xi, env = problem.space.default, problem.eval_env
    acts = {
        "up": _hopper_swing(env, 0.1, 1.0, offset=(0.2, -0.2, 0.1)),
        "fall": _hopper_swing(env, 0.4, 2.0),
    }
    runs = {k: problem.evaluation_episodes(a, xi, 2)[0] for k, a in acts.items()}
    assert [len(r) for r in runs["up"]] == [101, 101]
    assert all(len(r) <= 21 for r in runs["fall"])  # fell by step 20
    demo_frames = np.concatenate(problem.demo_positions)
    plain = {k: wasserstein(np.concatenate(r), demo_frames) for k, r in runs.items()}
    assert plain["fall"] < 0.8 * plain["up"]  # the exposure, as reported on Hopper
    scores = {k: problem.evaluate(a, xi, 2) for k, a in acts.items()}
    assert scores["up"]["distance_stacked"] == pytest.approx(plain["up"], abs=1e-12)
    assert scores["fall"]["distance_stacked"] > 10 * scores["up"]["distance_stacked"]
    assert scores["fall"]["distance_mean"] > 10 * scores["up"]["distance_mean"]


def _walker_gait():
    """The walker example's hand-written stepping gait (``examples/walker/record_demos.py``)."""
    path = Path(__file__).resolve().parents[1] / "examples/walker/record_demos.py"
    spec = importlib.util.spec_from_file_location("walker_record_demos", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_real_evaluation_scores_a_fall_above_a_gait_that_stays_up():
    """Through ``Problem.evaluate`` (what the loop's evaluations, ``coil evaluate`` and the
    reproduction's scores run) on the walker example, which ends an episode when it falls."""
    walker = _walker_gait()
    env = make(walker.BODY, max_episode_steps=100)
    demos = record(env, walker.stepping_gait(env), 3, seed=0, source="stepping gait")
    config = RunConfig().with_overrides(
        {"task": body_task_name(walker.BODY), "method": "sail", "schedule.max_episode_steps": 100}
    )
    problem = Problem(config, demos)
    assert problem.early_end() == EarlyEnd(101, 2 * math.sqrt(6))  # 3 markers per leg
    xi = problem.space.default
    wide = walker.stepping_gait(problem.eval_env, amplitude=1.0)  # steps too wide, stays up
    policies = {
        "up": lambda obs, x: wide(obs),
        "fall": lambda obs, x: np.array([-0.1, 0, 0, -0.1, 0, 0]),  # leans, falls
    }
    runs = {k: problem.evaluation_episodes(p, xi, 2) for k, p in policies.items()}
    assert [len(r) for r in runs["up"][0]] == [101, 101]
    assert all(len(r) <= 25 for r in runs["fall"][0])  # fell within 24 steps
    demo_frames = np.concatenate(problem.demo_positions)
    plain = {k: wasserstein(np.concatenate(r[0]), demo_frames) for k, r in runs.items()}
    assert plain["fall"] < plain["up"]  # what the plain distance said
    scores = {k: problem.evaluate(p, xi, 2) for k, p in policies.items()}
    assert scores["up"]["distance_stacked"] == pytest.approx(plain["up"], abs=1e-12)
    assert scores["fall"]["distance_stacked"] > 5 * scores["up"]["distance_stacked"]
    assert scores["fall"]["distance_mean"] > 5 * scores["up"]["distance_mean"]
    # y(ξ) and probes (the loop's episode distances) follow the same rule
    queue = EpisodeDistances(problem.demo_positions, "euclidean", False, problem.early_end())
    for positions in runs["fall"][0]:
        queue.submit(None, positions)
    per_episode = [d for _, d in queue.collect()]
    assert np.mean(per_episode) == pytest.approx(scores["fall"]["distance_mean"], abs=1e-12)
