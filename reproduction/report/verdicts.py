"""The verdict rule and the claims it judges: a claim "A is better than B" (or than a number), its
verdict from the test of the two cells in the campaign's family, and the claims of a section as a table and
in a few lines."""

from __future__ import annotations

import dataclasses
import math

from reproduction.report.cells import Cells, label_text
from reproduction.report.comparisons import LEVEL, MIN_SEEDS, OURS, PAPER, VERDICTS, Comparison, Family
from reproduction.report.tables import fmt

# Labels a claim row already names ("predators" in "whose predators win"): a side prints their values bare.
_ROLES = ("predators", "prey")

VERDICT_RULE = (
    'Every comparison is a test. A claim "A is better than B" compares the two cells\' seed means: their '
    "difference with its 95% Welch t interval and Welch's two-sided t-test (scipy; it does not assume equal "
    "spreads, and is valid at any number of seeds >= 2 for roughly normal seed values). A claim against a "
    "number (\"below 40%\") is Student's one-sample t-test of A's seeds against it; a fraction of failed runs "
    "is Fisher's exact test of the two counts; Table II's cross-play compares the runs of the side that "
    "differs, each run's mean over the other side's runs. **The family** is every comparison a campaign's "
    "section gives a verdict on (its claims tables, the hypotheses tables and the findings in its prose); "
    f"their p-values are corrected together with Holm-Bonferroni (statsmodels). A claim **holds** when its "
    f"corrected p is below {LEVEL} and the difference goes the claimed way, **does not hold** when the "
    "corrected p is below it and the difference goes the other way, and is **inconclusive** otherwise, so the "
    f"chance of any false holds / does-not-hold in a campaign is at most {LEVEL:.0%}. A cell with fewer than "
    f"{MIN_SEEDS} finished seeds gets **pending**. Every comparison row prints the difference with its "
    "interval, p and the corrected p. Per-cell intervals: Student's t 95% interval over seeds (a valid 95% "
    "interval at any n >= 2 for normal values; at n = 3 it is wide, as it must be); for a fraction of runs "
    "the exact binomial (Clopper-Pearson) interval; for a cross-play cell the two-way bootstrap over both "
    "sides' runs (nominal 95%; with 5 runs a side it is rough)."
)


@dataclasses.dataclass
class Claim:
    """The paper says ``a`` is better than ``b`` (a cell) or than a number, on ``metric``."""

    quote: str
    row: str  # where, in words
    metric: str
    a: dict
    b: dict | float
    higher_is_better: bool = True


def _diff(c: Comparison | None) -> str:
    if c is None:
        return "–"
    if math.isnan(c.low):
        return f"{c.diff:+.2f}"
    return f"{c.diff:+.2f} [{c.low:+.2f}, {c.high:+.2f}]"


def p_text(p: float | None) -> str:
    """A p-value as the tables print it (3 decimals, or 1e-05 style below 0.001; "–" for none)."""
    return "–" if p is None or math.isnan(p) else f"{p:.3f}" if p >= 0.001 else f"{p:.0e}"


def family_of(whose: str) -> str:
    """The family a claims table's comparisons are corrected in: the paper's claims, or ours."""
    return PAPER if whose == "paper's claim" else OURS


def claims_table(cells: Cells, claims: list[Claim], whose: str = "paper's claim") -> list[str]:
    """The claims as rows: each cell's mean and interval, A - B with its 95% interval, the test's p,
    the family's corrected p and the verdict."""
    family = family_of(whose)
    lines = [
        f"| {whose} | where | metric | A | A: mean [95% CI] | B | B: mean [95% CI] | A - B [95% CI] | test | p "
        "| corrected p | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        a_ci = cells.ci(c.metric, **c.a)
        a_n = len(cells.values(c.metric, **c.a))
        if isinstance(c.b, dict):
            b_ci, b_name = cells.ci(c.metric, **c.b), label_text(c.b)
            b_text = fmt(b_ci, len(cells.values(c.metric, **c.b)))
        else:
            b_text, b_name = f"{c.b:g}", "the number"
        comparison = cells.compare(c.metric, c.a, c.b)
        cells.show(c.metric, c.a, c.b, family)
        better = "higher" if c.higher_is_better else "lower"
        lines.append(
            f"| {c.quote} | {c.row} | {c.metric} ({better} is better) | {label_text(c.a)} | {fmt(a_ci, a_n)} | "
            f"{b_name} | {b_text} | {_diff(comparison)} | {comparison.test if comparison else '–'} | "
            f"{p_text(comparison.p if comparison else None)} | "
            f"{p_text(cells.corrected_p(c.metric, c.a, c.b, family))} | "
            f"**{cells.verdict(c.metric, c.a, c.b, c.higher_is_better, family)}** |"
        )
    return lines


def prose_comparisons_table(family: Family, name: str) -> list[str]:
    """The comparisons of ``family`` (called ``name``) whose verdicts the section gives in prose, not in a
    table row: each with its difference, interval, test, p, corrected p and verdict."""
    rest = family.unshown()
    if not rest:
        return []
    return [
        "",
        f"The comparisons of {name} whose verdicts the text above gives (A - B, as the text compares them):",
        "",
        "| comparison | A - B [95% CI] | test | p | corrected p | verdict |",
        "|---|---|---|---|---|---|",
        *(f"| {said} | {_diff(c)} | {c.test} | {p_text(c.p)} | {p_text(p)} | **{v}** |" for said, c, p, v in rest),
    ]


def claim_in_words(c: Claim) -> str:
    """ "A > B" (or "<" where lower is better) in the labels that tell A from B."""
    op = ">" if c.higher_is_better else "<"
    if not isinstance(c.b, dict):
        return f"{label_text(c.a)} {op} {c.b:g}"
    diff = [k for k in dict.fromkeys([*c.a, *c.b]) if c.a.get(k) != c.b.get(k)]
    return f"{label_text(c.a, diff, _ROLES)} {op} {label_text(c.b, diff, _ROLES)}"


def verdict_summary(cells: Cells, claims: list[Claim], whose: str = "paper's claim") -> list[str]:
    """The claims table in a few lines: how many comparisons got each verdict, and which, by where
    and metric."""
    by: dict[str, dict[str, list[str]]] = {v: {} for v in VERDICTS}
    for c in claims:
        v = cells.verdict(c.metric, c.a, c.b, c.higher_is_better, family_of(whose))
        by[v].setdefault(f"{c.row} ({c.metric})", []).append(claim_in_words(c))
    plural = {"holds": "hold", "does not hold": "do not hold"}
    counts = ", ".join(
        f"{n} {plural.get(v, v) if n != 1 else v}" for v in VERDICTS if (n := sum(map(len, by[v].values())))
    )
    lines = [f"**In short** (by the verdict rule, over the {len(claims)} comparisons of the table below): {counts}."]
    for v in VERDICTS:
        if by[v]:
            lines.append(f"- **{v}**: " + "; ".join(f"{where}: {', '.join(items)}" for where, items in by[v].items()))
    return lines
