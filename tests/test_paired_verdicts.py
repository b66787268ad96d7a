"""The paired verdict rule: one-sided Wilcoxon p < 0.05 and a BCa interval below 0 (holds), an
interval above 0 (does not hold), otherwise not decidable; checked against SciPy by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from coil.reproduce.claims import FAILS, HOLDS, UNDECIDED
from coil.reproduce.paired import paired_below

B = {s: 0.6 + 0.02 * s for s in range(6)}


def test_a_method_lower_on_every_one_of_six_seeds_ends_below():
    a = {s: B[s] - 0.3 - 0.01 * s for s in range(6)}
    v = paired_below(a, B)
    assert v.verdict == HOLDS
    # every difference negative: the exact one-sided p is 2^-6
    assert v.p_value == pytest.approx(1 / 64)
    assert v.high < 0 and v.low < v.mean_difference < v.high
    assert v.improvement == 1.0 and v.seeds == tuple(range(6))
    assert "holds (mean A − B -0.325" in v.describe() and "p = 0.016" in v.describe()


def test_a_method_higher_on_every_seed_does_not_end_below():
    a = {s: B[s] + 0.2 + 0.01 * s for s in range(6)}
    v = paired_below(a, B)
    assert v.verdict == FAILS and v.low > 0 and v.improvement == 0.0


def test_mixed_differences_are_not_decidable_and_the_interval_is_scipys_bca():
    diffs = np.array([-0.3, 0.1, -0.2, 0.15, -0.05, 0.02])
    a = {s: B[s] + d for s, d in enumerate(diffs)}
    v = paired_below(a, B)
    assert v.verdict == UNDECIDED
    ref = stats.wilcoxon(diffs, alternative="less").pvalue
    assert v.p_value == pytest.approx(ref)
    assert v.low < 0 < v.high
    assert v.improvement == pytest.approx(3 / 6)


def test_only_shared_seeds_pair_and_too_few_pairs_are_not_decidable():
    a = {0: 0.1, 1: 0.1, 2: 0.1, 7: 0.1}
    v = paired_below(a, B)
    assert v.seeds == (0, 1, 2) and v.verdict == UNDECIDED and math.isnan(v.p_value)
    assert "3 paired seeds, 5 needed" in v.describe()


def test_the_verdict_is_reproducible():
    a = {s: B[s] + d for s, d in enumerate([-0.3, 0.1, -0.2, 0.15, -0.05, 0.02])}
    assert paired_below(a, B) == paired_below(a, B)
