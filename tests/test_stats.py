"""rllib_damarl.analysis.stats: the t intervals and Welch tests behind the report's verdicts, against
SciPy and against what they must do on synthetic data whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from rllib_damarl.analysis.stats import one_sample, t_combination, t_interval, welch


@pytest.mark.parametrize("seed", range(5))
def test_welch_is_scipys_ttest_ind_with_unequal_variances(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(1.0, 1.0, 5), rng.normal(0.0, 3.0, 4)
    d = welch(a, b)
    ref = scipy.stats.ttest_ind(a, b, equal_var=False)
    ci = ref.confidence_interval(0.95)
    assert d.value == pytest.approx(a.mean() - b.mean())
    assert (d.low, d.high) == (pytest.approx(ci.low), pytest.approx(ci.high))
    assert d.p_two_sided == pytest.approx(ref.pvalue)
    assert d.p_greater == pytest.approx(scipy.stats.ttest_ind(a, b, equal_var=False, alternative="greater").pvalue)
    assert d.p_less == pytest.approx(scipy.stats.ttest_ind(a, b, equal_var=False, alternative="less").pvalue)


def test_one_sample_and_t_interval_are_scipys():
    v = np.array([0.2, 0.5, 0.4, 0.35, 0.1])
    d = one_sample(v, 0.4)
    assert d.p_less == pytest.approx(scipy.stats.ttest_1samp(v, 0.4, alternative="less").pvalue)
    mean, lo, hi = t_interval(v)
    ref = scipy.stats.t.interval(0.95, v.size - 1, loc=v.mean(), scale=scipy.stats.sem(v))
    assert mean == pytest.approx(v.mean()) and (lo, hi) == (pytest.approx(ref[0]), pytest.approx(ref[1]))
    one = t_interval([3.0])
    assert one[0] == 3.0 and math.isnan(one[1]) and math.isnan(one[2])  # no interval from one value


def test_the_t_interval_covers_at_its_level_where_three_seeds_range_covers_75_percent():
    """Normal samples of 3: the 95% t interval covers the true mean ~95% of the time; the range of the
    three values (what a percentile bootstrap of three values returns) covers it 75% (1 - 2 / 2^3)."""
    rng = np.random.default_rng(0)
    draws = rng.normal(0.0, 1.0, (4000, 3))
    t_cover = np.mean([lo <= 0.0 <= hi for _, lo, hi in map(t_interval, draws)])
    range_cover = np.mean((draws.min(1) <= 0.0) & (0.0 <= draws.max(1)))
    assert abs(t_cover - 0.95) < 0.015 and abs(range_cover - 0.75) < 0.03


def test_a_combination_of_four_groups_is_a_gaps_growth():
    """(D10 - M10) - (D1 - M1) with weights +1 -1 -1 +1: the value, and Satterthwaite's df of two
    groups reduce to Welch's."""
    d10, m10, d1, m1 = [10.0, 11.0, 12.0], [1.0, 2.0, 3.0], [5.0, 5.5, 6.0], [4.0, 4.5, 5.0]
    g = t_combination([d10, m10, d1, m1], [1, -1, -1, 1])
    assert g.value == pytest.approx((11 - 2) - (5.5 - 4.5)) and g.low < g.value < g.high and g.p_greater < 0.01
    two = t_combination([d10, m10], [1, -1])
    assert two == welch(d10, m10)


def test_degenerate_groups():
    no_spread = welch([1.0, 1.0, 1.0], [0.5, 0.5])
    assert no_spread.p_greater == 0.0 and no_spread.low == no_spread.high == 0.5
    assert welch([1.0, 1.0], [1.0, 1.0]).p_two_sided == 1.0
    lone = welch([1.0], [0.0, 1.0])
    assert lone.value == 0.5 and math.isnan(lone.p_greater)  # one value: no test
    for bad in (([], [1.0]), ([1.0, float("nan")], [1.0, 2.0])):
        with pytest.raises(ValueError):
            welch(*bad)
    with pytest.raises(ValueError, match="one weight per group"):
        t_combination([[1.0, 2.0]], [1, -1])
