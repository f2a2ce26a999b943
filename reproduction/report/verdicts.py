"""The verdict rule and the claims it judges: a claim "A is better than B" (or than a number), its
verdict from the two intervals, and the claims of a section as a table and in a few lines."""

from __future__ import annotations

import dataclasses

from reproduction.report.cells import MIN_SEEDS, Cells
from reproduction.report.tables import fmt

VERDICT_RULE = (
    'A claim "A is better than B" **holds** when the 95% confidence interval of A\'s mean lies entirely on '
    "the better side of B's interval (no overlap), **does not hold** when it lies entirely on the worse side, "
    'and is **inconclusive** when the two intervals overlap. A claim against a number ("below 40%") holds '
    "when A's whole interval is on the claimed side of it, does not hold when the whole interval is on the "
    f"other side, and is inconclusive otherwise. A cell with fewer than {MIN_SEEDS} finished seeds gets "
    "**pending**. Intervals: mean over seeds, 95% percentile bootstrap over seeds (10,000 resamples); for "
    "Table II's cross-play, where each run plays several cells, the two-way bootstrap that resamples the "
    "predators' runs and the prey's runs separately; for the intersection's fractions of failed runs, the exact "
    "binomial (Clopper-Pearson) interval."
)
VERDICTS = ("holds", "does not hold", "inconclusive", "pending")


def verdict(
    a: tuple[float, float, float] | None, b: tuple[float, float, float] | float | None, higher_is_better: bool = True
) -> str:
    """:data:`VERDICT_RULE` for "A better than B"; ``b`` an interval (mean, low, high) or a number;
    ``None`` for a cell without enough seeds."""
    if a is None or b is None:
        return "pending"
    b_low, b_high = (b, b) if isinstance(b, (int, float)) else (b[1], b[2])
    _, a_low, a_high = a
    if not higher_is_better:  # "A lower than B": mirror both
        a_low, a_high, b_low, b_high = -a_high, -a_low, -b_high, -b_low
    if a_low > b_high:
        return "holds"
    if a_high < b_low:
        return "does not hold"
    return "inconclusive"


@dataclasses.dataclass
class Claim:
    """The paper says ``a`` is better than ``b`` (a cell) or than a number, on ``metric``."""

    quote: str
    row: str  # where, in words
    metric: str
    a: dict
    b: dict | float
    higher_is_better: bool = True


def _label(d: dict) -> str:
    return " ".join(str(v) for v in d.values())


def claims_table(cells: Cells, claims: list[Claim], whose: str = "paper's claim") -> list[str]:
    lines = [
        f"| {whose} | where | metric | A | A: mean [95% CI] | B | B: mean [95% CI] | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        a_ci = cells.ci(c.metric, **c.a)
        a_n = len(cells.values(c.metric, **c.a))
        if isinstance(c.b, dict):
            b_ci, b_name = cells.ci(c.metric, **c.b), _label(c.b)
            b_text = fmt(b_ci, len(cells.values(c.metric, **c.b)))
        else:
            b_ci, b_text, b_name = float(c.b), f"{c.b:g}", "the number"
        better = "higher" if c.higher_is_better else "lower"
        lines.append(
            f"| {c.quote} | {c.row} | {c.metric} ({better} is better) | {_label(c.a)} | "
            f"{fmt(a_ci, a_n)} | {b_name} | {b_text} | **{verdict(a_ci, b_ci, c.higher_is_better)}** |"
        )
    return lines


def _side(labels: dict, keys: list[str]) -> str:
    return " ".join(
        str(labels[k]) if k in ("variant", "predators", "prey") else f"{k}={labels[k]}" for k in keys if k in labels
    )


def claim_in_words(c: Claim) -> str:
    """ "A > B" (or "<" where lower is better) in the labels that tell A from B."""
    op = ">" if c.higher_is_better else "<"
    if not isinstance(c.b, dict):
        return f"{_label(c.a)} {op} {c.b:g}"
    diff = [k for k in dict.fromkeys([*c.a, *c.b]) if c.a.get(k) != c.b.get(k)]
    return f"{_side(c.a, diff)} {op} {_side(c.b, diff)}"


def verdict_summary(cells: Cells, claims: list[Claim]) -> list[str]:
    """The claims table in a few lines: how many comparisons got each verdict, and which, by where
    and metric."""
    by: dict[str, dict[str, list[str]]] = {v: {} for v in VERDICTS}
    for c in claims:
        b = cells.ci(c.metric, **c.b) if isinstance(c.b, dict) else float(c.b)
        v = verdict(cells.ci(c.metric, **c.a), b, c.higher_is_better)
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
