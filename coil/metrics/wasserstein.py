"""Exact Wasserstein distances between sets of marker-feature samples.

The paper scores a morphology (the BO target y(ξ)) and every evaluation with the *exact* optimal
transport cost between imitator and demonstrator marker positions, so this module only ever calls
POT's network simplex (``ot.emd2``) and refuses a result the solver did not certify as optimal.

Two ground costs are offered:

- ``"euclidean"`` (default): W₁, "the average distance by which markers need to be moved" — the
  paper's definition.
- ``"sqeuclidean"``: W₂², what the authors' code reported (POT's default metric).

Feature selection: arrays are ``(N, F)``; with ``feature_names`` the default keeps only *position*
features (:func:`coil.markers.is_position`: ``limb/marker/pos_*/axis``, e.g.
``back/knee/pos_norm/x``), because the paper computes the distance on positions, so no scale
between positions and velocities is needed. Without names every column is used.

Episodes that end early (:class:`EarlyEnd`, terminating tasks only): an episode scores its
frames *and* the frames it did not live, each of the missing ones the absorbing state of DAC
(Kostrikov et al. 2019), a point at the largest cost any frame can have from any demonstration
frame. Without that, a robot that falls at step 20 near its start pose is scored on a few
frames close to the demonstrations' average pose and beats one that stays up and moves.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from itertools import combinations
from typing import Any, Literal

import numpy as np
import ot
from scipy.spatial.distance import cdist

from coil.markers import is_position

Ground = Literal["euclidean", "sqeuclidean"]
Select = Sequence[str] | Callable[[str], bool] | Literal["positions", "all"] | None

GROUNDS: tuple[str, ...] = ("euclidean", "sqeuclidean")

# POT's result code for a certified optimum (others: infeasible, unbounded, max iterations).
_OPTIMAL = 1


class NotConvergedError(RuntimeError):
    """The network simplex stopped before certifying optimality; its value would be inexact."""


def feature_columns(
    n_features: int, feature_names: Sequence[str] | None = None, select: Select = None
) -> np.ndarray:
    """Indices of the columns to compare.

    ``select`` is ``None``/``"positions"`` (position features; every column when there are no
    names), ``"all"``, a list of feature names, or a predicate on a name.
    """
    if feature_names is None:
        if select in (None, "positions", "all"):
            return np.arange(n_features)
        raise ValueError("select by name or predicate needs feature_names")
    names = list(feature_names)
    if len(names) != n_features:
        raise ValueError(f"{len(names)} feature names given for {n_features} feature columns")
    if select == "all":
        return np.arange(n_features)
    if select is None or select == "positions":
        cols = [i for i, n in enumerate(names) if is_position(n)]
        if not cols:
            raise ValueError(
                "no position features (names limb/marker/pos_*/axis) among "
                f"{names[:6]}{'...' if len(names) > 6 else ''}; pass select= explicitly"
            )
        return np.asarray(cols, dtype=np.intp)
    if callable(select):
        cols = [i for i, n in enumerate(names) if select(n)]
        if not cols:
            raise ValueError("the select predicate kept no feature")
        return np.asarray(cols, dtype=np.intp)
    if isinstance(select, str):
        raise ValueError(
            f"select must be 'positions', 'all', a list of names or a predicate, got {select!r}"
        )
    index = {n: i for i, n in enumerate(names)}
    missing = [s for s in select if s not in index]
    if missing:
        raise ValueError(f"selected features not in feature_names: {missing}")
    if not select:
        raise ValueError("select is an empty list")
    return np.asarray([index[s] for s in select], dtype=np.intp)


def _as_samples(x: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"{what} must have shape (N, F), got {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{what} is empty (0 samples)")
    if arr.shape[1] == 0:
        raise ValueError(f"{what} has no features")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{what} contains a non-finite value at sample {bad[0]}, "
            f"feature {bad[1]}: {arr[bad[0], bad[1]]}"
        )
    return arr


def _check_ground(ground: str) -> None:
    if ground not in GROUNDS:
        raise ValueError(f"ground must be one of {GROUNDS}, got {ground!r}")


def cost_matrix(a: np.ndarray, b: np.ndarray, ground: Ground = "euclidean") -> np.ndarray:
    """Pairwise ground costs, float64, from exact coordinate differences.

    ``scipy``'s ``cdist`` subtracts coordinates rather than expanding ``|a|²+|b|²-2ab``, so
    identical points cost exactly 0 (the expansion leaves ~1e-8 after the square root).
    """
    _check_ground(ground)
    return cdist(a, b, metric=ground)


def _emd2(m: np.ndarray, num_iter_max: int, rows: np.ndarray | None = None) -> float:
    """Exact OT cost, uniform weights (or ``rows``' on the rows); raises unless the solver
    certifies optimality.

    No orientation trick: which side as rows runs faster depends on the data (1.4x either way
    in measurements on Gaussian vs gait-like samples), so the caller's layout is kept.
    """
    n, k = m.shape
    a = np.full(n, 1.0 / n) if rows is None else rows
    cost, log = ot.emd2(a, np.full(k, 1.0 / k), m, numItermax=num_iter_max, log=True)
    if log["result_code"] != _OPTIMAL:
        raise NotConvergedError(
            f"ot.emd2 did not reach optimality on a {n}x{k} problem "
            f"(result_code={log['result_code']}, warning={log['warning']!r}); "
            f"raise num_iter_max (now {num_iter_max})"
        )
    return float(cost)


def default_num_iter_max(n: int, k: int) -> int:
    """An iteration cap far above what the network simplex needs, so it never stops early.

    Pivots grow roughly like the number of cells; 100 per cell with a 10⁷ floor is generous, and a
    certified-optimal check guards the rest.
    """
    return max(10_000_000, 100 * n * k)


#: The rule of a task that never ends episodes early, in words (results record the rule).
PLAIN_RULE = "every lived frame weighs the same (the task does not end episodes early)"


@dataclass(frozen=True)
class EarlyEnd:
    """How an episode that ends before its step limit is scored, on a task whose episodes end
    when the robot falls: as ``frames`` frames, the ones it did not live spent in the absorbing
    state, which is at ground cost ``cost`` from every demonstration frame.

    With ``cost`` at least the largest cost between any frame and any demonstration frame
    (:func:`absorbing_cost`), putting a lived frame in place of an absorbing one never raises
    the distance (the same transport plan costs no more): an episode that falls at step t is
    never closer than any episode that lives on past t, and in particular than one that stays
    up. The distance splits exactly: every unit of absorbing mass costs ``cost`` wherever it
    goes, so an episode with ``missing`` frames scores ``cost · missing / frames`` plus the
    cheapest match of its lived frames to the rest of the demonstrations' mass.

    The alternatives fail that test. Scoring the lived frames alone (uniform weights: the plain
    distance) lets 20 frames near the start pose, close to the demonstrations' average pose,
    beat a whole episode that moves; repeating the last frame for the missing steps scores a
    robot lying still near that pose as a statue there, which can still win.
    """

    frames: int
    cost: float

    def missing(self, n_frames: int) -> int:
        """Absorbing frames added to an episode of ``n_frames`` lived frames."""
        return max(0, self.frames - n_frames)

    def describe(self) -> str:
        """The rule in words, as results record it."""
        return (
            f"an episode that ends early is padded to {self.frames} frames with the absorbing "
            f"state, at cost {self.cost:.6g} from every demonstration frame"
        )


def absorbing_cost(n_markers: int, ground: Ground = "euclidean") -> float:
    """The absorbing state's cost: the diameter of the compared space of ``n_markers`` markers.

    Each compared marker lies within the unit ball about its reference point: ``pos_norm`` is
    its position from the limb base over the limb's reach (the cumulative segment length), and
    the humanoid's head (``pos_rel``, metres) sits 0.2–0.3 m from the torso. Two frames are
    then at most ``2·√M`` apart (W₁), ``4·M`` in W₂². A frame outside (other position
    features) still cannot undercut the rule: a solve takes the larger of this and the largest
    cost it meets.
    """
    _check_ground(ground)
    if n_markers < 1:
        raise ValueError(f"absorbing_cost needs at least one marker, got {n_markers}")
    return 2.0 * math.sqrt(n_markers) if ground == "euclidean" else 4.0 * n_markers


def _padded(
    frames: np.ndarray, demo: np.ndarray, ground: str, absorbed: int, cost: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cost matrix and row weights of ``frames`` followed by ``absorbed`` absorbing frames
    (one row, their weight) against ``demo``; the absorbing row costs at least every real one."""
    n = len(frames)
    m = np.empty((n + 1, len(demo)))
    cdist(frames, demo, metric=ground, out=m[:n])
    m[n] = max(cost, float(m[:n].max()))
    total = n + absorbed
    rows = np.full(n + 1, 1.0 / total)
    rows[n] = absorbed / total
    return m, rows


def wasserstein(
    a: np.ndarray,
    b: np.ndarray,
    ground: Ground = "euclidean",
    *,
    feature_names: Sequence[str] | None = None,
    select: Select = None,
    num_iter_max: int | None = None,
    absorbed: int = 0,
    absorbing_cost: float = 0.0,
) -> float:
    """Exact Wasserstein distance between two uniformly weighted sample sets of shape (N, F).

    Returns W₁ for ``ground="euclidean"`` and W₂² for ``"sqeuclidean"``. ``absorbed``: ``a``
    is followed by that many frames of the absorbing state at ``absorbing_cost`` from every
    frame of ``b`` (:class:`EarlyEnd`).
    """
    a = _as_samples(a, "a")
    b = _as_samples(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"feature dimensions differ: a has {a.shape[1]}, b has {b.shape[1]}")
    cols = feature_columns(a.shape[1], feature_names, select)
    if absorbed < 0:
        raise ValueError(f"absorbed must be a number of frames ≥ 0, got {absorbed}")
    if absorbed:
        _check_ground(ground)
        m, rows = _padded(a[:, cols], b[:, cols], ground, absorbed, absorbing_cost)
        return _emd2(m, num_iter_max or default_num_iter_max(*m.shape), rows)
    m = cost_matrix(a[:, cols], b[:, cols], ground)
    return _emd2(m, num_iter_max or default_num_iter_max(*m.shape))


def _episodes(episodes: Sequence[np.ndarray], what: str) -> list[np.ndarray]:
    if len(episodes) == 0:
        raise ValueError(f"{what}: no episodes")
    eps = [_as_samples(e, f"{what}[{i}]") for i, e in enumerate(episodes)]
    dims = {e.shape[1] for e in eps}
    if len(dims) != 1:
        raise ValueError(f"{what}: episodes have different feature dimensions {sorted(dims)}")
    return eps


def _workers(workers: int | None, n_jobs: int) -> int:
    # POT's solver releases the GIL, so threads run solves truly in parallel.
    if workers is None:
        workers = os.cpu_count() or 1
    return max(1, min(int(workers), n_jobs))


Build = Callable[[], np.ndarray | tuple[np.ndarray, np.ndarray]]


def _solve_all(costs: list[Build], workers: int | None) -> list[float]:
    """Solve each problem (built lazily, so only ``workers`` cost matrices live at once); a
    builder gives a cost matrix, or one and its row weights."""

    def solve(build: Build) -> float:
        m, rows = build(), None
        if isinstance(m, tuple):
            m, rows = m
        return _emd2(m, default_num_iter_max(*m.shape), rows)

    n = _workers(workers, len(costs))
    if n == 1:
        return [solve(c) for c in costs]
    with ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(solve, costs))


def demonstrations_baseline(
    demo_episodes: Sequence[np.ndarray],
    ground: Ground = "euclidean",
    *,
    feature_names: Sequence[str] | None = None,
    select: Select = None,
    workers: int | None = 1,
) -> float:
    """Mean distance over unordered pairs of demonstration episodes.

    The paper's "Demonstrations" reference line: how far the demonstrator is from itself, i.e. the
    best an imitator can hope to score.
    """
    _check_ground(ground)
    eps = _episodes(demo_episodes, "demo_episodes")
    if len(eps) < 2:
        raise ValueError("demonstrations_baseline needs at least 2 demonstration episodes")
    cols = feature_columns(eps[0].shape[1], feature_names, select)
    eps = [np.ascontiguousarray(e[:, cols]) for e in eps]
    jobs = [
        partial(cost_matrix, eps[i], eps[j], ground) for i, j in combinations(range(len(eps)), 2)
    ]
    return float(np.mean(_solve_all(jobs, workers)))


def episode_distances(
    episodes: Sequence[np.ndarray],
    demo_episodes: Sequence[np.ndarray],
    ground: Ground = "euclidean",
    *,
    feature_names: Sequence[str] | None = None,
    select: Select = None,
    workers: int | None = 1,
    early_end: EarlyEnd | None = None,
) -> np.ndarray:
    """Distance of each episode to all demonstration frames stacked (one value per episode);
    with ``early_end``, an episode shorter than its ``frames`` is padded (:class:`EarlyEnd`)."""
    _check_ground(ground)
    eps = _episodes(episodes, "episodes")
    demos = _episodes(demo_episodes, "demo_episodes")
    if eps[0].shape[1] != demos[0].shape[1]:
        raise ValueError(
            f"feature dimensions differ: episodes have {eps[0].shape[1]}, "
            f"demonstrations have {demos[0].shape[1]}"
        )
    cols = feature_columns(eps[0].shape[1], feature_names, select)
    # Reuse: the stacked demonstrations are selected and laid out once for every episode.
    demo = np.ascontiguousarray(np.concatenate(demos)[:, cols])
    jobs: list[Build] = []
    for e in eps:
        frames = np.ascontiguousarray(e[:, cols])
        missing = 0 if early_end is None else early_end.missing(len(e))
        if missing:  # the episode as rows: its absorbing row is appended without a copy
            jobs.append(partial(_padded, frames, demo, ground, missing, early_end.cost))
        else:  # demonstrations as rows, as POT is usually called (faster on gait-like data)
            jobs.append(partial(cost_matrix, demo, frames, ground))
    return np.asarray(_solve_all(jobs, workers))


def morphology_distance(
    episodes: Sequence[np.ndarray],
    demo_episodes: Sequence[np.ndarray],
    ground: Ground = "euclidean",
    **options: Any,
) -> float:
    """The paper's BO target y(ξ): mean over ξ's episodes of distance(episode, all demo frames);
    ``options`` are :func:`episode_distances`' (``feature_names``, ``select``, ``workers``,
    ``early_end``)."""
    return float(np.mean(episode_distances(episodes, demo_episodes, ground, **options)))
