"""Exact Wasserstein distances checked against closed forms."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy import linalg, stats

from coil.metrics import (
    NotConvergedError,
    demonstrations_baseline,
    episode_distances,
    feature_columns,
    morphology_distance,
    wasserstein,
)

# The package re-exports the function `wasserstein`, which shadows the module attribute.
wmod = importlib.import_module("coil.metrics.wasserstein")

NAMES = [
    "back/knee/pos_norm/x",
    "back/knee/pos_norm/z",
    "back/knee/vel_rel/x",
    "back/knee/vel_rel/z",
    "torso/vel_abs/x",
]


def quantile_wasserstein(a: np.ndarray, b: np.ndarray, p: int) -> float:
    """W_p^p in 1-D: ∫₀¹ |F⁻¹(t) − G⁻¹(t)|^p dt for empirical quantile functions (exact)."""
    a, b = np.sort(a), np.sort(b)
    ts = np.union1d(np.arange(1, len(a) + 1) / len(a), np.arange(1, len(b) + 1) / len(b))
    lo = np.concatenate([[0.0], ts[:-1]])
    mid = (lo + ts) / 2
    qa = a[np.minimum((mid * len(a)).astype(int), len(a) - 1)]
    qb = b[np.minimum((mid * len(b)).astype(int), len(b) - 1)]
    return float(np.sum((ts - lo) * np.abs(qa - qb) ** p))


def gaussian_w2_squared(m1, s1, m2, s2) -> float:
    r1 = linalg.sqrtm(s1)
    cross = linalg.sqrtm(r1 @ s2 @ r1)
    return float(np.sum((m1 - m2) ** 2) + np.trace(s1 + s2 - 2 * np.real(cross)))


@pytest.mark.parametrize("ground", ["euclidean", "sqeuclidean"])
def test_identical_sets_are_zero(ground):
    x = np.random.default_rng(0).normal(size=(60, 4))
    assert wasserstein(x, x.copy(), ground) == 0.0
    assert wasserstein(x, x[::-1].copy(), ground) == pytest.approx(0.0, abs=1e-12)


def test_translation_closed_form():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(80, 3))
    c = np.array([0.3, -1.2, 0.5])
    # Translation is optimal for both costs (W1 by the triangle bound with the mean shift).
    assert wasserstein(x, x + c, "euclidean") == pytest.approx(np.linalg.norm(c), rel=1e-9)
    assert wasserstein(x, x + c, "sqeuclidean") == pytest.approx(np.sum(c**2), rel=1e-9)


@pytest.mark.parametrize("sizes", [(50, 50), (40, 70), (101, 33)])
def test_one_dimensional_quantile_formula(sizes):
    rng = np.random.default_rng(sum(sizes))
    a = rng.normal(size=sizes[0])
    b = rng.gamma(2.0, size=sizes[1])
    w1 = wasserstein(a[:, None], b[:, None], "euclidean")
    assert w1 == pytest.approx(quantile_wasserstein(a, b, 1), rel=1e-9)
    assert w1 == pytest.approx(stats.wasserstein_distance(a, b), rel=1e-9)
    w22 = wasserstein(a[:, None], b[:, None], "sqeuclidean")
    assert w22 == pytest.approx(quantile_wasserstein(a, b, 2), rel=1e-9)


def test_large_gaussian_samples_approach_closed_form():
    """n = 1500 per side in 2-D; empirical W₂² is biased up by O(log n / n), so allow 6%."""
    rng = np.random.default_rng(7)
    m1, m2 = np.array([0.0, 0.0]), np.array([1.0, 0.5])
    s1 = np.array([[1.0, 0.3], [0.3, 0.5]])
    s2 = np.array([[0.4, -0.1], [-0.1, 0.8]])
    n = 1500
    a = rng.multivariate_normal(m1, s1, size=n)
    b = rng.multivariate_normal(m2, s2, size=n)
    expected = gaussian_w2_squared(m1, s1, m2, s2)
    assert wasserstein(a, b, "sqeuclidean") == pytest.approx(expected, rel=0.06)


def test_position_selection_default():
    np.testing.assert_array_equal(feature_columns(5, NAMES), [0, 1])
    np.testing.assert_array_equal(feature_columns(5, NAMES, "all"), np.arange(5))
    np.testing.assert_array_equal(feature_columns(5, NAMES, ["torso/vel_abs/x"]), [4])
    np.testing.assert_array_equal(feature_columns(5, NAMES, lambda n: "vel" in n), [2, 3, 4])
    np.testing.assert_array_equal(feature_columns(3), [0, 1, 2])


def test_selection_changes_distance_only_through_chosen_columns():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(40, 5))
    b = a.copy()
    b[:, 2:] += 10.0  # velocities differ wildly, positions are identical
    assert wasserstein(a, b, feature_names=NAMES) == 0.0
    assert wasserstein(a, b, feature_names=NAMES, select="all") > 10.0


def test_selection_errors():
    with pytest.raises(ValueError, match="not in feature_names"):
        feature_columns(5, NAMES, ["nope"])
    with pytest.raises(ValueError, match="feature names given"):
        feature_columns(4, NAMES)
    with pytest.raises(ValueError, match="no position features"):
        feature_columns(1, ["torso/vel_abs/x"])
    with pytest.raises(ValueError, match="needs feature_names"):
        feature_columns(3, None, ["a"])


def test_input_errors():
    x = np.zeros((5, 3))
    with pytest.raises(ValueError, match="feature dimensions differ"):
        wasserstein(x, np.zeros((5, 2)))
    with pytest.raises(ValueError, match="empty"):
        wasserstein(x, np.zeros((0, 3)))
    bad = x.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite value at sample 2, feature 1"):
        wasserstein(x, bad)
    with pytest.raises(ValueError, match="ground must be"):
        wasserstein(x, x, "cosine")
    with pytest.raises(ValueError, match=r"shape \(N, F\)"):
        wasserstein(np.zeros(3), x)
    with pytest.raises(ValueError, match="no episodes"):
        morphology_distance([], [x])
    with pytest.raises(ValueError, match="different feature dimensions"):
        morphology_distance([x], [x, np.zeros((4, 2))])
    with pytest.raises(ValueError, match="at least 2"):
        demonstrations_baseline([x])
    with pytest.raises(ValueError, match=r"episodes\[1\] contains a non-finite"):
        episode_distances([x, bad], [x])


def test_not_converged_raises():
    rng = np.random.default_rng(3)
    with pytest.warns(UserWarning), pytest.raises(NotConvergedError, match="num_iter_max"):
        wasserstein(rng.normal(size=(30, 2)), rng.normal(size=(40, 2)), num_iter_max=3)


def test_orientation_does_not_change_value():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(90, 3)), rng.normal(size=(20, 3)) + 0.5
    assert wasserstein(a, b) == pytest.approx(wasserstein(b, a), rel=1e-12)
    m = wmod.cost_matrix(a, b)
    assert wmod._emd2(m, 10**7) == pytest.approx(wmod._emd2(m.T.copy(), 10**7), rel=1e-12)
    np.testing.assert_array_equal(m, wmod.cost_matrix(b, a).T)


@pytest.mark.parametrize("workers", [1, 2])
def test_morphology_distance_and_baseline(workers):
    rng = np.random.default_rng(5)
    demos = [rng.normal(size=(30, 5)) for _ in range(3)]
    episodes = [rng.normal(size=(25, 5)) + 0.2 for _ in range(4)]
    stacked = np.concatenate(demos)
    per_episode = [wasserstein(e, stacked, feature_names=NAMES) for e in episodes]
    got = episode_distances(episodes, demos, feature_names=NAMES, workers=workers)
    np.testing.assert_allclose(got, per_episode, rtol=1e-12)
    y = morphology_distance(episodes, demos, feature_names=NAMES, workers=workers)
    assert y == pytest.approx(np.mean(per_episode), rel=1e-12)
    pairs = [
        wasserstein(demos[i], demos[j], "sqeuclidean", feature_names=NAMES)
        for i, j in [(0, 1), (0, 2), (1, 2)]
    ]
    base = demonstrations_baseline(demos, "sqeuclidean", feature_names=NAMES, workers=workers)
    assert base == pytest.approx(np.mean(pairs), rel=1e-12)
