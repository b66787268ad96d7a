"""Paired verdicts: "A ends below B" decided on per-seed differences of runs that share a seed.

Two methods run on the same seed share the start body, the demonstrations and the environment
seeds, so the difference A − B on one seed removes what the seed alone does to both. The rule
(lower W₁ is better):

- **holds** when the one-sided Wilcoxon signed-rank test of the differences (alternative: they
  lie below 0) gives p < ``ALPHA`` *and* the 95 % BCa bootstrap interval of their mean lies
  below 0;
- **does not hold** when that interval lies above 0;
- **not decidable** otherwise, or with fewer than ``MIN_PAIRS`` pairs.

The probability of improvement is the share of pairs where A is lower (ties count half). Both
tests come from SciPy (``scipy.stats.wilcoxon``, ``scipy.stats.bootstrap``), seeded, so a report
regenerates byte for byte.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy import stats

from coil.reproduce.claims import FAILS, HOLDS, UNDECIDED

ALPHA = 0.05
CONFIDENCE = 0.95
MIN_PAIRS = 5  # with fewer, no one-sided Wilcoxon p can reach 0.05 (2^-4 = 0.0625)
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class PairedVerdict:
    """The verdict on "A ends below B" and the numbers behind it."""

    verdict: str
    seeds: tuple[int, ...]
    differences: tuple[float, ...]  # A − B per seed, in ``seeds`` order
    p_value: float  # one-sided Wilcoxon signed-rank (NaN: too few pairs)
    low: float  # the bootstrap interval of the mean difference (NaN: too few pairs)
    high: float
    improvement: float  # P(A < B) over the pairs, ties half

    @property
    def mean_difference(self) -> float:
        return float(np.mean(self.differences)) if self.differences else math.nan

    def describe(self) -> str:
        """One line: the verdict, the mean difference, its interval, p and P(A < B)."""
        if len(self.seeds) < MIN_PAIRS:
            return f"{self.verdict} ({len(self.seeds)} paired seeds, {MIN_PAIRS} needed)"
        return (
            f"{self.verdict} (mean A − B {self.mean_difference:+.3f}, 95 % BCa interval "
            f"[{self.low:+.3f}, {self.high:+.3f}], one-sided Wilcoxon p = {self.p_value:.3f}, "
            f"P(A < B) = {self.improvement:.2f}, n = {len(self.seeds)})"
        )


def paired_below(a: Mapping[int, float], b: Mapping[int, float]) -> PairedVerdict:
    """Whether A ends below B on the seeds both have (``{seed: W₁}``; see the module text)."""
    seeds = tuple(sorted(s for s in a.keys() & b.keys() if _finite(a[s]) and _finite(b[s])))
    diff = np.array([a[s] - b[s] for s in seeds], dtype=np.float64)
    improvement = float(np.mean((diff < 0) + 0.5 * (diff == 0))) if len(diff) else math.nan
    if len(diff) < MIN_PAIRS:
        return PairedVerdict(
            UNDECIDED, seeds, tuple(diff), math.nan, math.nan, math.nan, improvement
        )
    p = float(stats.wilcoxon(diff, alternative="less").pvalue)
    low, high = mean_interval(diff)
    if p < ALPHA and high < 0:
        verdict = HOLDS
    elif low > 0:
        verdict = FAILS
    else:
        verdict = UNDECIDED
    return PairedVerdict(verdict, seeds, tuple(map(float, diff)), p, low, high, improvement)


def mean_interval(values: np.ndarray) -> tuple[float, float]:
    """The 95 % BCa bootstrap interval of the mean of ``values`` (seeded); a point interval
    when every value is the same (BCa is undefined there)."""
    if np.all(values == values[0]):
        return float(values[0]), float(values[0])
    res = stats.bootstrap(
        (values,),
        np.mean,
        confidence_level=CONFIDENCE,
        n_resamples=BOOTSTRAP_RESAMPLES,
        method="BCa",
        **{_RNG: np.random.default_rng(BOOTSTRAP_SEED)},
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


# SciPy 1.15 renamed the generator argument; the declared floor (1.11) knows the old name only.
_RNG = "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)
