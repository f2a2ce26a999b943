"""A comparison of two cells (or of a cell and a number) as a test, and the family of a campaign's
comparisons whose p-values are corrected together (Holm-Bonferroni).

The test: Welch's t for two cells of seeds (their difference with its 95% Welch interval, two-sided
p); Student's one-sample t for a cell against a number; Fisher's exact test for fractions of runs
(0 or 1 per run). :class:`Family` records every comparison a campaign's section gives a verdict on
and corrects their p-values with Holm's step-down method (``statsmodels``' ``multipletests``): a
comparison then *holds* when its corrected p is below :data:`LEVEL` and the difference goes the
claimed way, *does not hold* when it is below and goes the other way, and is *inconclusive* otherwise.
"""

from __future__ import annotations

import dataclasses
import json
import math

import scipy.stats
from statsmodels.stats.multitest import multipletests

from rllib_damarl.analysis.stats import one_sample, welch

LEVEL = 0.05  # family-wise, per family
PAPER, OURS = "the paper's claims", "our hypotheses"  # a campaign's two families
MIN_SEEDS = 2  # fewer finished seeds in a cell: no test yet ("pending")
VERDICTS = ("holds", "does not hold", "inconclusive", "pending")


@dataclasses.dataclass(frozen=True)
class Comparison:
    """A - B on one metric (B a cell, or a number when ``b_n`` is None), with its test."""

    a_mean: float
    a_n: int
    b_mean: float
    b_n: int | None
    diff: float  # A - B
    low: float  # the difference's 95% interval (nan for Fisher's test, which gives none)
    high: float
    p: float  # two-sided
    test: str  # "Welch t", "one-sample t", "Fisher exact", "exact binomial"


def compare(a: list[float], b: list[float] | float, fraction: bool = False) -> Comparison | None:
    """The test of A against B (:class:`Comparison`); None while a side has fewer than
    :data:`MIN_SEEDS` values. ``fraction``: the values are 0/1 per run (Fisher's exact test)."""
    if len(a) < MIN_SEEDS or (not isinstance(b, (int, float)) and len(b) < MIN_SEEDS):
        return None
    a_mean = sum(a) / len(a)
    if isinstance(b, (int, float)) and fraction:  # a fraction of runs against a number: the exact binomial test
        result = scipy.stats.binomtest(int(sum(a)), len(a), float(b))
        ci = result.proportion_ci(0.95, method="exact")
        diff = a_mean - float(b)
        return Comparison(
            a_mean, len(a), float(b), None, diff, ci.low - b, ci.high - b, float(result.pvalue), "exact binomial"
        )
    if isinstance(b, (int, float)):
        d = one_sample(a, float(b))
        return Comparison(a_mean, len(a), float(b), None, d.value, d.low, d.high, d.p_two_sided, "one-sample t")
    b_mean = sum(b) / len(b)
    if fraction:
        a_events, b_events = int(sum(a)), int(sum(b))
        table = [[a_events, len(a) - a_events], [b_events, len(b) - b_events]]
        p = float(scipy.stats.fisher_exact(table, alternative="two-sided").pvalue)
        return Comparison(a_mean, len(a), b_mean, len(b), a_mean - b_mean, math.nan, math.nan, p, "Fisher exact")
    d = welch(a, b)
    return Comparison(a_mean, len(a), b_mean, len(b), d.value, d.low, d.high, d.p_two_sided, "Welch t")


def decide(c: Comparison | None, p: float | None, higher_is_better: bool = True) -> str:
    """The verdict on "A better than B" from the comparison and its (corrected) p-value."""
    if c is None:
        return "pending"
    if p is None or math.isnan(p) or p >= LEVEL or c.diff == 0:
        return "inconclusive"
    return "holds" if (c.diff > 0) == higher_is_better else "does not hold"


def holm(pvalues: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (``statsmodels.stats.multitest.multipletests``)."""
    if not pvalues:
        return []
    return [float(p) for p in multipletests(pvalues, alpha=LEVEL, method="holm")[1]]


class Family:
    """The comparisons one campaign's section gives a verdict on, corrected together.

    The section is rendered more than once: each rendering records the comparisons it asks for
    (:meth:`verdict`), :meth:`settle` then corrects that set's p-values together; the next rendering
    decides with the corrected ones. Once a rendering asks for exactly the set it was corrected with,
    the family is that set (a verdict can decide which comparisons the prose goes on to make, hence
    the repetition)."""

    def __init__(self) -> None:
        self._adjusted: dict[str, float] = {}
        self._asked: dict[str, Comparison] = {}
        self._closed: set[str] | None = None
        self._said: dict[str, tuple[str, bool]] = {}  # key -> (the comparison in words, higher is better)
        self._shown: set[str] = set()  # this rendering's comparisons that a table row prints

    @staticmethod
    def key(scope: str, metric: str, a: dict, b: dict | float) -> str:
        """One comparison, whichever way round it is asked (A vs B and B vs A are one test)."""
        sides = sorted(json.dumps(x, sort_keys=True, default=str) for x in (a, b)) if isinstance(b, dict) else [a, b]
        return json.dumps([scope, metric, *sides], sort_keys=True, default=str)

    def verdict(self, key: str, c: Comparison | None, higher_is_better: bool = True, said: str = "") -> str:
        """The verdict on the comparison ``key`` (recorded for the next :meth:`settle`; ``said``: the
        comparison in words, for :meth:`unshown`)."""
        if c is not None and not math.isnan(c.p):
            self._asked[key] = c
            self._said[key] = (said or key, higher_is_better)
        return decide(c, self.corrected(key, c), higher_is_better)

    def show(self, key: str) -> None:
        """Marks the comparison ``key`` as printed in a table row of this rendering."""
        self._shown.add(key)

    def unshown(self) -> list[tuple[str, Comparison, float, str]]:
        """This rendering's comparisons that no table row prints (verdicts given in prose), in the order
        asked: (the comparison in words, its test, its corrected p, its verdict)."""
        out = []
        for key, c in self._asked.items():
            if key not in self._shown:
                said, higher_is_better = self._said[key]
                corrected = self.corrected(key, c)
                out.append((said, c, corrected, decide(c, corrected, higher_is_better)))
        return out

    def corrected(self, key: str, c: Comparison | None) -> float | None:
        """The comparison's Holm-corrected p-value (its own p before the family is first settled)."""
        if c is None:
            return None
        return self._adjusted.get(key, c.p)

    def settle(self) -> bool:
        """Corrects the comparisons asked for since the last call together; True if they are the ones
        corrected last time (the family is complete)."""
        asked, self._asked, self._shown = self._asked, {}, set()
        done = self._closed == set(asked)
        keys = sorted(asked)
        self._adjusted = dict(zip(keys, holm([asked[k].p for k in keys])))
        self._closed = set(asked)
        return done

    @property
    def size(self) -> int:
        return len(self._closed or ())
