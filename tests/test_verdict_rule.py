"""The report's verdict rule as a test (``reproduction/report/comparisons.py``): a real difference at
5 seeds a cell is called, no difference is not called more often than the level, for one comparison
and for a family corrected with Holm-Bonferroni; Holm's adjusted p-values on a family worked by hand;
the family a section's renderings settle on; claims against a number and fractions of runs.

Expected values come from scipy (``ttest_ind``, ``ttest_1samp``) or are worked out by hand in the
comments, not from the report's own output."""

from __future__ import annotations

import gc
import math

import numpy as np
import pytest
import scipy.stats

from reproduction.report import FAILED_RUN, Cells, Comparison, Family, compare, decide, holm
from reproduction.report.comparisons import LEVEL, MIN_SEEDS, OURS, PAPER

SEEDS = 5
DRAWS = 2_000  # null pairs for one comparison: the rate's Monte Carlo sd at 0.05 is sqrt(0.05 * 0.95 / 2000) = 0.005
FAMILIES, FAMILY_SIZE = 1_000, 20  # null families: the rate's Monte Carlo sd at 0.05 is 0.007
MARGIN = 3  # Monte Carlo sds above the level


def mc_margin(n: int, p: float = LEVEL) -> float:
    return MARGIN * math.sqrt(p * (1 - p) / n)


@pytest.fixture(autouse=True)
def fast_holm(monkeypatch):
    """statsmodels' ``multipletests`` (behind :func:`holm`) calls ``gc.collect()`` on every Holm correction,
    tenths of a second in a test process that has imported ray and torch: not collected in these tests
    (the thousand families of the Monte Carlo test, the renderings of the family tests); the correction
    itself is unchanged."""
    monkeypatch.setattr(gc, "collect", lambda generation=2: 0)


def _c(p: float, diff: float = 1.0) -> Comparison:
    """A comparison with a given p-value (a family's bookkeeping needs nothing else)."""
    return Comparison(diff, SEEDS, 0.0, SEEDS, diff, math.nan, math.nan, p, "Welch t")


# -- a real difference -------------------------------------------------------------------------------
def test_a_real_difference_at_five_seeds_holds_and_the_reverse_does_not_hold():
    """A = B + 3 at 5 seeds a cell, each of sd 1.19: Welch's t = 3 / sqrt(2 * 1.425 / 5) = 3.97 on 8 df, p =
    0.004 < 0.05: "A better than B" holds, "B better than A" does not hold (the same test), and with lower
    better the other way round. Over draws of 5 normal seeds a cell 3 sds apart the rule calls it nearly
    always, and never the wrong way."""
    a = [11.0, 12.5, 10.0, 13.0, 11.5]  # mean 11.6, squared deviations 0.36 + 0.81 + 2.56 + 1.96 + 0.01 = 5.7
    b = [x - 3.0 for x in a]  # the same spread: var 5.7 / 4 = 1.425 each
    c = compare(a, b)
    welch = scipy.stats.ttest_ind(a, b, equal_var=False)
    assert (c.test, c.a_n, c.b_n, c.a_mean, c.b_mean) == ("Welch t", 5, 5, pytest.approx(11.6), pytest.approx(8.6))
    assert c.diff == pytest.approx(3.0) and c.p == pytest.approx(welch.pvalue)
    assert c.p == pytest.approx(2 * scipy.stats.t.sf(3 / math.sqrt(2 * 1.425 / 5), 8))  # by hand: df 8 (equal n, var)
    assert (c.low, c.high) == pytest.approx(tuple(welch.confidence_interval(0.95)))
    assert c.p < LEVEL
    assert decide(c, c.p) == "holds"
    reverse = compare(b, a)
    assert reverse.diff == pytest.approx(-3.0) and reverse.p == pytest.approx(c.p)
    assert decide(reverse, reverse.p) == "does not hold"
    assert decide(c, c.p, higher_is_better=False) == "does not hold"
    assert decide(reverse, reverse.p, higher_is_better=False) == "holds"

    rng = np.random.default_rng(1)
    verdicts = [
        decide(c, c.p)
        for c in (compare(list(rng.normal(3.0, 1.0, SEEDS)), list(rng.normal(0.0, 1.0, SEEDS))) for _ in range(500))
    ]
    # Welch at 5 seeds and 3 sds: the noncentrality 3 / sqrt(2 / 5) = 4.7 on about 8 df gives power about 0.99
    assert verdicts.count("holds") / 500 >= 0.9 and verdicts.count("does not hold") == 0


def test_a_small_difference_or_few_seeds_is_not_called():
    """A difference of a third of the seeds' spread at 5 seeds: inconclusive; a cell of one seed: pending
    (no test); the level is strict (p = 0.05 is not below it) and a p of None or nan decides nothing."""
    a = [11.0, 12.5, 10.0, 13.0, 11.5]
    c = compare(a, [x - 0.4 for x in a])
    assert c.p > LEVEL and decide(c, c.p) == "inconclusive"
    assert MIN_SEEDS == 2
    assert compare(a[:1], a) is None and compare(a, a[:1]) is None and compare(a[:1], 0.0) is None
    assert decide(None, None) == "pending" and decide(compare(a[:2], a), 0.01) != "pending"
    assert decide(_c(0.0499), 0.0499) == "holds" and decide(_c(LEVEL), LEVEL) == "inconclusive"
    assert decide(_c(0.01), None) == "inconclusive" and decide(_c(0.01), math.nan) == "inconclusive"
    assert decide(_c(0.0, diff=0.0), 0.0) == "inconclusive"  # no difference has no direction


# -- no difference: the error rates --------------------------------------------------------------------
@pytest.mark.parametrize("sd_b", [1.0, 3.0], ids=["equal spreads", "B three times as spread"])
def test_no_difference_is_called_at_most_at_the_level(sd_b):
    """2,000 pairs of 5 normal seeds with equal means: the rule's false "holds" and false "does not hold"
    are each at most half the level (the two-sided test splits it), together at most the level (each
    with 3 Monte Carlo sds of margin), also when one cell's seeds spread three times as much (Welch's
    test does not assume equal spreads); and the test is not merely timid: it calls about 5%."""
    rng = np.random.default_rng(0)
    verdicts = []
    for _ in range(DRAWS):
        c = compare(list(rng.normal(0.0, 1.0, SEEDS)), list(rng.normal(0.0, sd_b, SEEDS)))
        verdicts.append(decide(c, c.p))
    holds, does_not = verdicts.count("holds") / DRAWS, verdicts.count("does not hold") / DRAWS
    assert holds <= LEVEL / 2 + mc_margin(DRAWS, LEVEL / 2)
    assert does_not <= LEVEL / 2 + mc_margin(DRAWS, LEVEL / 2)
    assert holds + does_not <= LEVEL + mc_margin(DRAWS)
    assert holds + does_not >= 0.02  # at 2,000 draws a rate of 0.05 is above 0.035 all but surely
    assert set(verdicts) <= {"holds", "does not hold", "inconclusive"}


def test_a_family_of_null_comparisons_is_called_at_most_at_the_level():
    """1,000 families of 20 comparisons with no difference (5 normal seeds a cell): with every p corrected
    by :func:`holm` the chance of any false verdict in a family is at most the level (+ 3 Monte Carlo
    sds); uncorrected it is about 1 - 0.95^20 = 0.64. A :class:`Family` that records the 20 and settles
    gives the same verdicts (checked on the first 100 families)."""
    rng = np.random.default_rng(2)
    any_false = any_false_uncorrected = 0
    for i in range(FAMILIES):
        cs = [compare(list(rng.normal(0.0, 1.0, SEEDS)), list(rng.normal(0.0, 1.0, SEEDS))) for _ in range(FAMILY_SIZE)]
        corrected = holm([c.p for c in cs])
        assert all(q >= c.p for q, c in zip(corrected, cs))
        verdicts = [decide(c, q) for c, q in zip(cs, corrected)]
        if i < 100:
            family = Family()
            for _ in range(2):
                from_family = [family.verdict(f"comparison {j:02d}", c) for j, c in enumerate(cs)]
                settled = family.settle()
            assert settled and family.size == FAMILY_SIZE and from_family == verdicts
        any_false += any(v != "inconclusive" for v in verdicts)
        any_false_uncorrected += any(decide(c, c.p) != "inconclusive" for c in cs)
    assert any_false / FAMILIES <= LEVEL + mc_margin(FAMILIES)
    assert any_false_uncorrected / FAMILIES > 0.5


# -- Holm's correction -------------------------------------------------------------------------------
def test_holm_on_a_family_worked_by_hand():
    """p = [0.01, 0.04, 0.03, 0.005]. Holm: sort ascending, multiply the i-th smallest (from 0) by m - i,
    then carry the running maximum (an adjusted p never falls below a smaller p's), capped at 1:
      0.005 * 4 = 0.02; 0.01 * 3 = 0.03; 0.03 * 2 = 0.06; 0.04 * 1 = 0.04 -> max(0.06, 0.04) = 0.06;
    so in the original order [0.03, 0.06, 0.06, 0.02]. Alone, 0.03 and 0.04 would hold; in this family
    of four they are inconclusive."""
    p = [0.01, 0.04, 0.03, 0.005]
    assert holm(p) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert [decide(_c(x), q) for x, q in zip(p, holm(p))] == ["holds", "inconclusive", "inconclusive", "holds"]
    assert [decide(_c(x), x) for x in p] == ["holds"] * 4
    assert holm([]) == [] and holm([0.3]) == pytest.approx([0.3])  # a family of one: its own p
    assert holm([0.5, 0.6]) == pytest.approx([1.0, 1.0])  # 0.5 * 2 = 1.0; 0.6 * 1 -> max(1.0, 0.6); capped at 1


# -- the family --------------------------------------------------------------------------------------
def test_a_comparison_asked_for_after_anothers_verdict_joins_the_family():
    """A section asks for Y only once X holds. The first rendering decides by the comparisons' own p-values
    and asks X, Y and Z; :meth:`Family.settle` corrects those three together (not complete yet: False);
    the second rendering asks the same three with corrected p (X 0.003, Y and Z 0.06, as Holm gives for
    [0.001, 0.03, 0.04]) and settles (True). Y is in the family though it is asked only after X's verdict."""
    family = Family()
    p = {"X": 0.001, "Y": 0.03, "Z": 0.04}

    def render() -> dict[str, str]:
        out = {"X": family.verdict("X", _c(p["X"]))}
        if out["X"] == "holds":
            out["Y"] = family.verdict("Y", _c(p["Y"]))
        out["Z"] = family.verdict("Z", _c(p["Z"]))
        return out

    assert family.size == 0 and family.corrected("Y", _c(p["Y"])) == p["Y"]  # before it settles: its own p
    assert render() == {"X": "holds", "Y": "holds", "Z": "holds"}
    assert family.settle() is False and family.size == 3
    assert render() == {"X": "holds", "Y": "inconclusive", "Z": "inconclusive"}
    assert family.settle() is True and family.size == 3
    assert [family.corrected(k, _c(p[k])) for k in "XYZ"] == pytest.approx([0.003, 0.06, 0.06])
    assert family.corrected("W", None) is None


def test_the_comparisons_no_table_row_prints_are_listed_with_their_tests():
    """A section prints X as a table row (:meth:`Family.show`) and decides Y and Z in prose: after the family
    settles, :meth:`Family.unshown` lists Y and Z (not X) in the order asked, each with its words, its test,
    its Holm-corrected p (Holm of [0.001, 0.03, 0.2]: 0.003, 0.06, 0.2) and the verdict by it; and the
    report's table of them prints each one's difference with its interval, p and corrected p."""
    from reproduction.report.verdicts import prose_comparisons_table

    family = Family()
    p = {"X": 0.001, "Y": 0.03, "Z": 0.2}

    def render() -> None:
        family.verdict("X", _c(p["X"]), said="X in words")
        family.show("X")
        family.verdict("Y", Comparison(2.0, 5, 1.0, 5, 1.0, 0.25, 1.75, p["Y"], "Welch t"), said="Y in words")
        family.verdict("Z", _c(p["Z"], diff=-1.0), higher_is_better=False, said="Z in words")

    render()
    family.settle()
    render()
    rest = family.unshown()
    assert [(said, c.p, corrected, verdict) for said, c, corrected, verdict in rest] == [
        ("Y in words", p["Y"], pytest.approx(0.06), "inconclusive"),
        ("Z in words", p["Z"], pytest.approx(0.2), "inconclusive"),
    ]
    table = prose_comparisons_table(family, OURS)
    assert "| Y in words | +1.00 [+0.25, +1.75] | Welch t | 0.030 | 0.060 | **inconclusive** |" in table
    assert "| Z in words | -1.00 | Welch t | 0.200 | 0.200 | **inconclusive** |" in table
    assert not any("X in words" in line for line in table)
    assert family.settle() is True  # the next rendering starts with nothing shown
    assert [said for said, *_ in family.unshown()] == []  # nothing asked since
    family.show("Y")
    family.show("Z")
    render()
    assert family.unshown() == [] and prose_comparisons_table(family, OURS) == []


def test_a_comparison_that_a_corrected_verdict_asks_for_joins_the_family_in_a_later_rendering():
    """A section asks for Y (p 0.001) only where X is not shown: the first rendering (X's own p 0.03 holds)
    does not ask for it; corrected with Z (p 0.04), X's 0.06 is inconclusive, so the second asks for Y and
    the family changes (False); the third is corrected with Y (X and Z 0.06, Y 0.003) and asks the same."""
    family = Family()
    p = {"X": 0.03, "Y": 0.001, "Z": 0.04}

    def render() -> set[str]:
        asked = {"X", "Z"}
        if family.verdict("X", _c(p["X"])) != "holds":
            family.verdict("Y", _c(p["Y"]))
            asked.add("Y")
        family.verdict("Z", _c(p["Z"]))
        return asked

    assert render() == {"X", "Z"} and family.settle() is False
    assert render() == {"X", "Y", "Z"} and family.settle() is False
    assert render() == {"X", "Y", "Z"} and family.settle() is True and family.size == 3


def test_a_family_whose_membership_flips_with_its_own_correction_never_settles():
    """Y (p 0.03) is asked only while Z (p 0.04) holds, and with Y in the family Z's corrected p is 0.06:
    the renderings alternate between {Z} and {Y, Z}, and :meth:`Family.settle` never says the family is
    complete (the page stops after a fixed number of renderings)."""
    family = Family()

    def render() -> None:
        if family.verdict("Z", _c(0.04)) == "holds":
            family.verdict("Y", _c(0.03))

    results = []
    for _ in range(6):
        render()
        results.append(family.settle())
    assert results == [False] * 6


def test_a_vs_b_and_b_vs_a_are_one_comparison():
    """:meth:`Family.key` is the same whichever way round a comparison is asked, so a claim and a finding
    that compare the same two cells count once in the family (with opposite verdicts, by direction); a
    different metric, scope or number is another comparison."""
    a, b = {"task": "navigation", "variant": "DAMA"}, {"variant": "MA", "task": "navigation"}
    key = Family.key("trials", "team_return", a, b)
    assert key == Family.key("trials", "team_return", b, a)
    assert key == Family.key("trials", "team_return", dict(reversed(a.items())), b)  # the labels' order neither
    assert key != Family.key("trials", "success_rate", a, b) and key != Family.key("pairs", "team_return", a, b)
    assert Family.key("trials", "team_return", a, 0.4) != Family.key("trials", "team_return", a, 0.5)

    records = [
        {"trial": {"labels": {**labels, "seed": s}}, "final_eval": {"team_return": {"mean": x}}}
        for labels, xs in ((a, [11.0, 12.5, 10.0, 13.0, 11.5]), (b, [8.0, 9.5, 7.0, 10.0, 8.5]))
        for s, x in enumerate(xs)
    ]
    cells = Cells(records)
    assert cells.verdict("team_return", a, b) == "holds" and cells.verdict("team_return", b, a) == "does not hold"
    assert cells.verdict("team_return", b, a, higher_is_better=False) == "holds"
    assert cells.families[OURS].settle() is False and cells.families[OURS].size == 1
    assert cells.families[PAPER].settle() is False and cells.families[PAPER].size == 0  # OURS is the default
    assert cells.corrected_p("team_return", a, b) == cells.corrected_p("team_return", b, a)


# -- against a number, and fractions -----------------------------------------------------------------
def test_a_claim_against_a_number_is_a_one_sample_t_test():
    """ "MA's success rate is below 40%" at 5 seeds 0.29..0.33 (mean 0.31, squared deviations summing to
    0.001, sd sqrt(0.001 / 4) = 0.0158): t = -0.09 / (0.0158 / sqrt 5) = -12.7 on 4 df, p < 0.001: holds
    (lower is better); the difference's interval is scipy's interval of the mean minus 0.4. At 0.38..0.42
    (mean 0.40) it is inconclusive."""
    a = [0.30, 0.32, 0.31, 0.29, 0.33]
    c = compare(a, 0.4)
    ref = scipy.stats.ttest_1samp(a, 0.4)
    assert (c.test, c.b_mean, c.b_n, c.diff) == ("one-sample t", 0.4, None, pytest.approx(-0.09))
    assert c.p == pytest.approx(ref.pvalue)
    assert c.p == pytest.approx(2 * scipy.stats.t.cdf(-0.09 / (math.sqrt(0.001 / 4) / math.sqrt(5)), 4))  # by hand
    assert (c.low, c.high) == pytest.approx(tuple(x - 0.4 for x in ref.confidence_interval(0.95)))
    assert decide(c, c.p, higher_is_better=False) == "holds"
    assert decide(c, c.p) == "does not hold"  # "above 40%"
    near = compare([0.40, 0.42, 0.41, 0.39, 0.38], 0.4)
    assert near.p == pytest.approx(scipy.stats.ttest_1samp([0.40, 0.42, 0.41, 0.39, 0.38], 0.4).pvalue)
    assert decide(near, near.p, higher_is_better=False) == "inconclusive"


def test_a_fraction_of_failed_runs_is_fishers_exact_test():
    """0 of 10 runs failed against 10 of 10: with 10 failures among 20 runs, of the C(20, 10) equally likely
    ways they fall, two are as extreme as observed (all in B, all in A): two-sided p = 2 / C(20, 10) =
    1.1e-5, holds (fewer failures is better). 1 of 10 against 3 of 10 is inconclusive: p = 0.58 (the
    tables with P <= P(observed): x = 0, 1, 3, 4 of A's 10 among 4 failures, scipy's two-sided test). The
    same counts through cells of runs (a run fails below 50% success) give the same test."""
    c = compare([0.0] * 10, [1.0] * 10, fraction=True)
    assert (c.test, c.diff, c.a_n, c.b_n) == ("Fisher exact", -1.0, 10, 10)
    assert math.isnan(c.low) and math.isnan(c.high)  # Fisher's test gives no interval of the difference
    assert c.p == pytest.approx(2 / math.comb(20, 10))
    assert decide(c, c.p, higher_is_better=False) == "holds"
    # 4 failures among 20, x of them in A's 10: P(x) = C(4, x) C(16, 10 - x) / C(20, 10), symmetric in x <-> 4 - x;
    # P(2) = 6 * 12870 / 184756 = 0.418 is the only table more likely than P(1) = P(3) = 4 * 11440 / 184756 = 0.248.
    some = compare([1.0] + [0.0] * 9, [1.0] * 3 + [0.0] * 7, fraction=True)
    assert some.p == pytest.approx(1 - 6 * math.comb(16, 8) / math.comb(20, 10))
    assert some.p == pytest.approx(scipy.stats.fisher_exact([[1, 9], [3, 7]]).pvalue)
    assert decide(some, some.p, higher_is_better=False) == "inconclusive"
    records = [
        {"trial": {"labels": {"variant": v, "seed": s}}, "final_eval": {"success_rate": {"mean": success}}}
        for v, success in (("DAMA", 0.93), ("MA", 0.12))
        for s in range(10)
    ]
    cells = Cells(records)
    via = cells.compare(FAILED_RUN, {"variant": "DAMA"}, {"variant": "MA"})
    assert (via.test, via.p) == ("Fisher exact", pytest.approx(c.p))
    assert cells.verdict(FAILED_RUN, {"variant": "DAMA"}, {"variant": "MA"}, higher_is_better=False) == "holds"
