"""Confidence intervals and one exact test (a leaf module): the campaign report's intervals over
seeds and the robustness curves' intervals over episodes are the same percentile bootstrap; the
report's fractions of failed runs get the exact binomial interval and Fisher's exact test instead."""

from __future__ import annotations

import math

import numpy as np


def bootstrap_ci(values, level: float = 0.95, resamples: int = 10_000, seed: int = 0) -> tuple[float, float, float]:
    """(mean, low, high): the mean of ``values`` and the percentile bootstrap interval of the mean."""
    v = np.asarray(values, float)
    if v.size == 0:
        raise ValueError("bootstrap_ci of no values")
    if not np.isfinite(v).all():
        raise ValueError(f"bootstrap_ci of non-finite values {v.tolist()}")
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, v.size, size=(resamples, v.size))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    return float(v.mean()), float(np.quantile(means, alpha)), float(np.quantile(means, 1.0 - alpha))


def bootstrap_combination_ci(
    groups: list, weights: list[float], level: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> tuple[float, float, float]:
    """(value, low, high) of ``sum(w * mean(group))`` over independent groups (e.g. a gap DAMA - MA:
    weights +1, -1), each group resampled on its own; the percentile bootstrap interval."""
    if len(groups) != len(weights) or not groups:
        raise ValueError(
            f"bootstrap_combination_ci needs one weight per group, got {len(groups)} groups and {len(weights)} weights"
        )
    rng = np.random.default_rng(seed)
    value, draws = 0.0, np.zeros(resamples)
    for values, w in zip(groups, weights):
        v = np.asarray(values, float)
        if v.size == 0 or not np.isfinite(v).all():
            raise ValueError(f"bootstrap_combination_ci of an empty or non-finite group {v.tolist()}")
        value += w * v.mean()
        draws += w * v[rng.integers(0, v.size, size=(resamples, v.size))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    return float(value), float(np.quantile(draws, alpha)), float(np.quantile(draws, 1.0 - alpha))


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


def fisher_exact_fewer(a_events: int, a_n: int, b_events: int, b_n: int) -> float:
    """One-sided Fisher exact test that group A has the event (e.g. a failed run) less often than
    group B: P(X <= a_events) for X hypergeometric, A's count when the ``a_events + b_events`` events
    fall at random among the ``a_n + b_n`` units. Exact for any counts, where a bootstrap interval of
    a fraction of 0 events collapses to [0, 0]."""
    if not (0 <= a_events <= a_n and 0 <= b_events <= b_n) or a_n + b_n == 0:
        raise ValueError(
            f"fisher_exact_fewer needs 0 <= events <= n per group, got {a_events}/{a_n} and {b_events}/{b_n}"
        )
    n, k = a_n + b_n, a_events + b_events
    return float(sum(math.comb(k, x) * math.comb(n - k, a_n - x) for x in range(0, a_events + 1)) / math.comb(n, a_n))


def binomial_ci(events: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """(fraction, low, high): ``events / n`` and its exact (Clopper-Pearson) interval, the one for a
    fraction of units with an event (e.g. failed runs), where a percentile bootstrap of 0 of n
    events collapses to [0, 0]. For X binomial(n, p), ``low`` solves P(X >= events) = (1 - level) / 2
    and ``high`` solves P(X <= events) = (1 - level) / 2 (0 and 1 at the ends)."""
    if not (0 <= events <= n and n > 0) or not 0 < level < 1:
        raise ValueError(f"binomial_ci needs 0 <= events <= n, n > 0 and 0 < level < 1, got {events}/{n}, {level}")
    alpha = (1.0 - level) / 2.0

    def cdf(j: int, p: float) -> float:  # P(X <= j), decreasing in p
        return sum(math.comb(n, x) * p**x * (1 - p) ** (n - x) for x in range(j + 1))

    def solve(j: int, target: float) -> float:  # the p where cdf(j, p) falls to target (bisection)
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if cdf(j, mid) > target else (lo, mid)
        return (lo + hi) / 2

    low = 0.0 if events == 0 else solve(events - 1, 1.0 - alpha)
    high = 1.0 if events == n else solve(events, alpha)
    return events / n, low, high
