"""Intervals and tests of means (a leaf module): Student's t interval of a mean and Welch's t test of a
difference (or of any combination of independent groups' means), the tests behind the campaign
report's verdicts; the percentile bootstrap (the robustness curves' intervals over episodes); the
two-way bootstrap of a crossed design (Table II's cross-play, which SciPy lacks); and, for fractions of
runs, the exact binomial interval."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.stats


def bootstrap_ci(values, level: float = 0.95, resamples: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the mean of ``values`` and the percentile bootstrap interval of the mean
    (``scipy.stats.bootstrap``); one value is its own interval."""
    v = np.asarray(values, float)
    if v.size == 0:
        raise ValueError("bootstrap_ci of no values")
    if not np.isfinite(v).all():
        raise ValueError(f"bootstrap_ci of non-finite values {v.tolist()}")
    if v.size == 1:
        return float(v[0]), float(v[0]), float(v[0])
    ci = scipy.stats.bootstrap(
        (v,),
        np.mean,
        confidence_level=level,
        n_resamples=resamples,
        method="percentile",
        rng=np.random.default_rng(seed),
    ).confidence_interval
    return float(v.mean()), float(ci.low), float(ci.high)


def bootstrap_crossed_ci(
    matrix, level: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> tuple[float, float, float]:
    """(mean, low, high) of a crossed design's grand mean (``matrix[p, q]``: row unit p against
    column unit q, e.g. the predators of run p against the prey of run q): the two-way
    ("pigeonhole", Owen 2007) bootstrap, rows and columns resampled independently, so that a run
    that enters several cells counts once, not once per cell."""
    m = np.asarray(matrix, float)
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"bootstrap_crossed_ci needs a non-empty 2-d matrix, got shape {m.shape}")
    if not np.isfinite(m).all():
        raise ValueError(f"bootstrap_crossed_ci of non-finite values {m.tolist()}")
    rng = np.random.default_rng(seed)
    p, q = m.shape
    rows = rng.multinomial(p, np.full(p, 1.0 / p), size=resamples)  # (R, P): how often each row is drawn
    cols = rng.multinomial(q, np.full(q, 1.0 / q), size=resamples)
    means = np.einsum("rp,pq,rq->r", rows, m, cols) / (p * q)
    alpha = (1.0 - level) / 2.0
    return float(m.mean()), float(np.quantile(means, alpha)), float(np.quantile(means, 1.0 - alpha))


def binomial_ci(events: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """(fraction, low, high): ``events / n`` and its exact (Clopper-Pearson) interval
    (``scipy.stats.binomtest(...).proportion_ci``), the one for a fraction of units with an event (e.g.
    failed runs), where a percentile bootstrap of 0 of n events collapses to [0, 0]."""
    if not (0 <= events <= n and n > 0) or not 0 < level < 1:
        raise ValueError(f"binomial_ci needs 0 <= events <= n, n > 0 and 0 < level < 1, got {events}/{n}, {level}")
    ci = scipy.stats.binomtest(events, n).proportion_ci(level, method="exact")
    return events / n, float(ci.low), float(ci.high)


def t_interval(values, level: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): the mean of ``values`` and Student's t interval of it (``scipy.stats.t``),
    a valid ``level`` interval at any n >= 2 for roughly normal values (a percentile bootstrap of
    three values is their range, which covers about 75%). One value: (value, nan, nan)."""
    v = _finite(values, "t_interval")
    mean = float(v.mean())
    if v.size < 2:
        return mean, math.nan, math.nan
    sem = float(v.std(ddof=1)) / math.sqrt(v.size)
    half = float(scipy.stats.t.ppf(0.5 + level / 2.0, v.size - 1)) * sem
    return mean, mean - half, mean + half


@dataclass(frozen=True)
class Difference:
    """A linear combination of independent groups' means (e.g. A - B, or a gap's growth) with its
    Welch (Satterthwaite) t interval and test of "the combination is 0"."""

    value: float  # sum(w * mean(group))
    low: float  # the interval at the level asked for (nan if a group has fewer than 2 values)
    high: float
    p_greater: float  # one-sided p-value of H0 "value <= 0" against "value > 0"
    p_less: float  # one-sided p-value of H0 "value >= 0" against "value < 0"
    df: float  # Welch-Satterthwaite degrees of freedom

    @property
    def p_two_sided(self) -> float:
        return min(1.0, 2.0 * min(self.p_greater, self.p_less))


def welch(a, b, level: float = 0.95) -> Difference:
    """mean(a) - mean(b), Welch's t interval and one-sided p-values (``scipy.stats.ttest_ind`` with
    ``equal_var=False``: the same numbers, checked in the tests)."""
    return t_combination([a, b], [1.0, -1.0], level)


def t_combination(groups: list, weights: list[float], level: float = 0.95) -> Difference:
    """``sum(w * mean(group))`` over independent groups with Welch's t interval and tests: standard
    error sqrt(sum w^2 s^2 / n), Satterthwaite's degrees of freedom. SciPy tests two groups
    (``ttest_ind``) but not a combination of several (a gap's growth, DAMA - MA at k=10 minus at
    k=1), so it is written here. Groups with no spread at all (every s = 0) give p 0 or 1 by the
    combination's sign (0.5 each at exactly 0) and a zero-width interval; a group of one value gives
    nan (no test)."""
    if len(groups) != len(weights) or not groups:
        raise ValueError(f"t_combination needs one weight per group, got {len(groups)} groups and {len(weights)}")
    vs = [_finite(g, "t_combination") for g in groups]
    value = float(sum(w * v.mean() for v, w in zip(vs, weights)))
    if any(v.size < 2 for v in vs):
        return Difference(value, math.nan, math.nan, math.nan, math.nan, math.nan)
    terms = [w * w * v.var(ddof=1) / v.size for v, w in zip(vs, weights)]
    se2 = float(sum(terms))
    if se2 == 0.0:
        p = 0.0 if value > 0 else 1.0 if value < 0 else 0.5
        return Difference(value, value, value, p, 0.5 if value == 0 else 1.0 - p, math.inf)
    df = se2**2 / sum(t * t / (v.size - 1) for t, v in zip(terms, vs))
    se, t = math.sqrt(se2), value / math.sqrt(se2)
    half = float(scipy.stats.t.ppf(0.5 + level / 2.0, df)) * se
    return Difference(
        value, value - half, value + half, float(scipy.stats.t.sf(t, df)), float(scipy.stats.t.cdf(t, df)), df
    )


def one_sample(values, threshold: float, level: float = 0.95) -> Difference:
    """mean(values) - threshold with Student's t interval and one-sided p-values (a claim against a
    number, e.g. "MA's success rate is below 40%"; ``scipy.stats.ttest_1samp``)."""
    v = _finite(values, "one_sample")
    return t_combination([v - threshold], [1.0], level)


def _finite(values, what: str) -> np.ndarray:
    v = np.asarray(values, float).reshape(-1)
    if v.size == 0:
        raise ValueError(f"{what} of no values")
    if not np.isfinite(v).all():
        raise ValueError(f"{what} of non-finite values {v.tolist()}")
    return v
