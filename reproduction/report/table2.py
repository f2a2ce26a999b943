"""Table II (predator-prey cross-play: every run's predators against every run's prey at the same
delay): the paper's claims, the cells beside the paper's numbers, in words, and at which scale."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reproduction.crossplay import pair_records
from reproduction.report.aggregate_view import View
from reproduction.report.cells import Cells
from reproduction.report.paper import T2_BEST, T2_SHIFT, T2_SHIFT_LARGE_S, T2_SHIFT_SMALL_S, TABLE2
from reproduction.report.section import Measured, Section
from reproduction.report.verdicts import Claim

ORDER = ("DAMA", "MA", "DA", "DDPG")  # each side's variants, in the paper table's order


def claims() -> list[Claim]:
    out = []
    for d in TABLE2:
        for other in ("MA", "DA", "DDPG"):
            out.append(
                Claim(
                    T2_BEST,
                    f"{d} s, against the DDPG prey",
                    "touches_per_episode",
                    {"delay_s": d, "predators": "DAMA", "prey": "DDPG"},
                    {"delay_s": d, "predators": other, "prey": "DDPG"},
                )
            )
        for other in ("MA", "DA", "DDPG"):
            out.append(
                Claim(
                    T2_BEST,
                    f"{d} s, the DDPG predators: DAMA prey vs {other} prey",
                    "touches_per_episode",
                    {"delay_s": d, "predators": "DDPG", "prey": "DAMA"},
                    {"delay_s": d, "predators": "DDPG", "prey": other},
                    higher_is_better=False,
                )
            )
    # The improvement over the DDPG predators against the same prey is larger for MA than for DA at
    # 0.2 s (and the other way round at 0.6 s): MA's predators score more than DA's, over all prey.
    small, large = T2_SHIFT_SMALL_S, T2_SHIFT_LARGE_S
    out.append(
        Claim(
            T2_SHIFT,
            f"{small} s, over all prey",
            "touches_per_episode",
            {"delay_s": small, "predators": "MA"},
            {"delay_s": small, "predators": "DA"},
        )
    )
    out.append(
        Claim(
            T2_SHIFT,
            f"{large} s, over all prey",
            "touches_per_episode",
            {"delay_s": large, "predators": "DA"},
            {"delay_s": large, "predators": "MA"},
        )
    )
    return out


def tables(pairs: Cells) -> list[str]:
    """Per delay: ours (mean [95% CI] over seed pairs) beside the paper's (mean ± std), and the
    paper's improvement columns (touches minus the DDPG predators' against the same prey)."""
    lines = []
    for d in TABLE2:
        if not pairs.values("touches_per_episode", delay_s=d):
            continue
        lines += [
            "",
            f"Touches per episode at {d} s (rows: the prey's algorithm; columns: the predators'; "
            "ours: mean [two-way bootstrap interval, nominal 95%] over every pair of a predators' run and a prey's "
            "run, each side's runs resampled; n: the pairs; paper: mean ± std):",
            "",
            "| prey | "
            + " | ".join(f"{v} predators" for v in ORDER)
            + " | improvement DAMA / MA / DA (ours) | (paper) |",
            "|---|" + "---|" * (len(ORDER) + 2),
        ]
        for prey in ORDER:
            cells, means = [], {}
            for pred in ORDER:
                ci = pairs.ci("touches_per_episode", delay_s=d, predators=pred, prey=prey)
                paper = TABLE2[d][prey][pred]
                if ci:
                    m, lo, hi = ci
                    means[pred] = m
                    cells.append(f"{m:.1f} [{lo:.1f}, {hi:.1f}] / {paper[0]} ± {paper[1]}")
                else:
                    cells.append(f"– / {paper[0]} ± {paper[1]}")
            ours = " / ".join(f"{means[v] - means['DDPG']:.1f}" for v in ORDER[:3]) if len(means) == len(ORDER) else "–"
            paper_imp = " / ".join(f"{TABLE2[d][prey][v][0] - TABLE2[d][prey]['DDPG'][0]:.1f}" for v in ORDER[:3])
            lines.append(f"| {prey} | " + " | ".join(cells) + f" | {ours} | {paper_imp} |")
    return lines


def _ranks(x: list[float]) -> np.ndarray:
    """Ranks 1..n, ties at their average rank."""
    x = np.asarray(x, float)
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):
        ranks[x == v] = ranks[x == v].mean()
    return ranks


def findings(pairs: Cells) -> list[str]:
    """Table II in words, per complete delay: whose predators touch most against each prey, and which
    prey holds the DDPG predators lowest (the paper: DAMA's, in every row and at every delay)."""
    parts = []
    for d in TABLE2:
        mean = {
            (pred, prey): np.mean(v)
            for pred in ORDER
            for prey in ORDER
            if (v := pairs.values("touches_per_episode", delay_s=d, predators=pred, prey=prey))
        }
        if len(mean) < len(ORDER) ** 2:
            continue
        best: dict[str, list[str]] = {}
        for prey in ORDER:
            best.setdefault(max(ORDER, key=lambda pred: mean[(pred, prey)]), []).append(prey)
        tops = "; ".join(
            f"{pred}'s " + ("against every prey" if len(prey) == len(ORDER) else f"against the {', '.join(prey)} prey")
            for pred, prey in best.items()
        )
        hardest = min(ORDER, key=lambda prey: mean[("DDPG", prey)])
        parts.append(f"at {d} s, {tops}, and the DDPG predators touch least against the {hardest} prey")
    if not parts:
        return []
    return [
        "",
        "**In words** (seed-pair means; the verdicts above say which differences the intervals "
        "support): the predators that touch most against each prey are "
        + "; ".join(parts)
        + ". The paper has DAMA's predators the strongest against every prey and the DAMA prey the "
        "hardest for the DDPG predators, at every delay. Fig. 4's predator-prey (above: predators "
        "trained against a fixed prey) is the closest measurement we have of why centralized critics' "
        "predators trail (the same predators' settings; there the prey is fixed, here it learns too).",
    ]


def scale(pairs: Cells) -> list[str]:
    """Ours against the paper's Table II cell by cell, per delay with all 16 cells: the ratio of the
    paper's number to ours (the scale) and the rank correlation over the cells (the pattern)."""
    rows = []
    for d in TABLE2:
        ours, paper = [], []
        for prey in ORDER:
            for pred in ORDER:
                v = pairs.values("touches_per_episode", delay_s=d, predators=pred, prey=prey)
                if v:
                    ours.append(float(np.mean(v)))
                    paper.append(TABLE2[d][prey][pred][0])
        if len(ours) < len(ORDER) ** 2:
            continue
        ratio = np.array(paper) / np.maximum(np.array(ours), 1e-9)
        rho = float(np.corrcoef(_ranks(ours), _ranks(paper))[0, 1])
        rows.append(
            f"| {d} | {min(ours):.2f} to {max(ours):.2f} | {min(paper):.1f} to {max(paper):.1f} | "
            f"{np.median(ratio):.1f} ({ratio.min():.1f} to {ratio.max():.1f}) | {rho:.2f} |"
        )
    if not rows:
        return []
    return [
        "",
        "Ours against the paper's numbers, over the 16 cells of each delay: the scale (the paper's "
        "number divided by ours, median and range) and the pattern (Spearman rank correlation of the "
        "16 cells; 1: the same order). In MPE's predator-prey every predator is rewarded +10 for each "
        "touch by any predator, so one predator's episode return is 10 x the touches: a ratio near 10 "
        "is what the paper's table shows if its numbers are a predator's return rather than touches "
        "(the paper does not define its count; the authors' scenario file is not published).",
        "",
        "| delay_s | ours (touches per episode) | paper | paper / ours: median (range) | rank correlation |",
        "|---|---|---|---|---|",
    ] + rows


def _judged(cells: Cells, root: Path) -> Cells:
    """The claims judge the cross-play's pairs of runs, not the trials."""
    return Cells(pair_records(root), families=cells.families, scope="cross-play pairs")


def _intro(m: Measured) -> list[str]:
    if m.judged.records:
        return []
    return ["", "The cross-play runs once all 12 trials of a delay have finished (`damarl campaign run table2`)."]


SECTION = Section(
    title="Table II: predator-prey cross-play",
    claims=claims,
    groups=(["delay_s", "variant"], ["touches_per_episode", "team_return"]),
    judged=_judged,
    intro=_intro,
    analysis=lambda m: findings(m.judged) + tables(m.judged) + scale(m.judged),
    views=(
        View(
            "Table II, the predators",
            "touches_per_episode",
            ("delay_s",),
            "predators",
            (("DAMA", "MA"), ("DAMA", "DA"), ("DAMA", "DDPG"), ("MA", "DDPG"), ("DA", "DDPG")),
            judged=True,
            scope_note="a run: one run's predators against every prey run",
        ),
    ),
)
