"""Fig. 5 (delay sensitivity, DAMA vs MA along the delay k): the paper's claims per panel, the DAMA - MA
gap and whether it grows, how settled the runs are, the short delays where MA keeps up, and the plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reproduction.report.aggregate_view import View
from reproduction.report.cells import LATE_FRACTION, LATE_SWING, MIN_SEEDS, Cells, curve_mean
from reproduction.report.comparisons import PAPER, Comparison, Family
from reproduction.report.paper import (
    FIG5_DEGRADE,
    FIG5_EXCEPTION,
    FIG5_EXCEPTION_BELOW_S,
    FIG5_EXCEPTION_DT,
    FIG5_EXCEPTION_TASK,
    FIG5_QUOTE,
)
from reproduction.report.plots import save
from reproduction.report.section import Section
from reproduction.report.tables import fmt
from reproduction.report.verdicts import Claim, p_text
from reproduction.trials import FINAL_EVAL_EPISODES
from rllib_damarl.analysis.plotting import pyplot
from rllib_damarl.analysis.stats import Difference, t_combination, t_interval

KS = (1, 2, 4, 7, 10)  # the delays DAMA and MA each run at (k=0 is one run of both)


def claims() -> list[Claim]:
    out = []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            for k in KS:
                where = f"{task}, dt {dt} s, k={k} ({k * dt:.1f} s)"
                cell = {"task": task, "dt": dt, "k": k}
                if (task, dt) == (FIG5_EXCEPTION_TASK, FIG5_EXCEPTION_DT) and k * dt < FIG5_EXCEPTION_BELOW_S - 1e-9:
                    out.append(
                        Claim(
                            FIG5_EXCEPTION, where, "team_return", {**cell, "variant": "MA"}, {**cell, "variant": "DAMA"}
                        )
                    )
                else:
                    out.append(
                        Claim(FIG5_QUOTE, where, "team_return", {**cell, "variant": "DAMA"}, {**cell, "variant": "MA"})
                    )
            for variant in ("DAMA", "MA"):
                out.append(
                    Claim(
                        FIG5_DEGRADE,
                        f"{task}, dt {dt} s: k=0 vs k=10",
                        "team_return",
                        {"task": task, "dt": dt, "k": 0},
                        {"task": task, "dt": dt, "k": 10, "variant": variant},
                    )
                )
    return out


def gap(cells: Cells, task: str, dt: float, ks: tuple[int, ...]) -> tuple[Difference | None, int]:
    """The DAMA - MA gap in greedy team return at one delay (``ks = (k,)``: DAMA's seed mean minus MA's)
    or its growth between two (``ks = (k_hi, k_lo)``: gap(k_hi) - gap(k_lo)), with its Welch 95% interval
    and test (:func:`~rllib_damarl.analysis.stats.t_combination` over the two or four groups of seeds),
    and the fewest seeds of the groups it uses: ``None`` while one has fewer than :data:`MIN_SEEDS`."""
    groups = [cells.values("team_return", task=task, dt=dt, k=k, variant=v) for k in ks for v in ("DAMA", "MA")]
    weights = [1, -1, -1, 1][: len(groups)]
    n = min(map(len, groups))
    return (t_combination(groups, weights) if n >= MIN_SEEDS else None), n


def _interval(d: Difference | None) -> tuple[float, float, float] | None:
    return None if d is None else (d.value, d.low, d.high)


def gap_table(cells: Cells) -> list[str]:
    """The paper's "the performance gap gets more significant as the delay time increases": per panel,
    the gap DAMA - MA at each k and its growth gap(k=10) - gap(k=1) (:func:`gap`), judged against 0
    by the rule's "claim against a number"."""
    lines = []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            if not cells.values("team_return", task=task, dt=dt):
                continue
            cols = [fmt(_interval(d), n) for d, n in (gap(cells, task, dt, (k,)) for k in KS)]
            growth, n = gap(cells, task, dt, (KS[-1], KS[0]))
            key = Family.key(cells.scope, "gap growth", {"task": task, "dt": dt, "ks": [KS[-1], KS[0]]}, 0.0)
            test = (
                None
                if growth is None
                else Comparison(
                    growth.value,
                    n,
                    0.0,
                    None,
                    growth.value,
                    growth.low,
                    growth.high,
                    growth.p_two_sided,
                    "Welch t, 4 cells",
                )
            )
            word = cells.families[PAPER].verdict(key, test)
            cells.families[PAPER].show(key)
            lines.append(
                f"| {task} | {dt} | " + " | ".join(cols) + f" | {fmt(_interval(growth), n)} | "
                f"{p_text(None if test is None else test.p)} | "
                f"{p_text(cells.families[PAPER].corrected(key, test))} | **{word}** |"
            )
    if not lines:
        return []
    head = " | ".join(f"k={k}" for k in KS)
    return [
        "",
        "### The DAMA - MA gap along the delay",
        "",
        f"{FIG5_QUOTE}: the gap in greedy team return (DAMA's seed mean minus MA's, with Welch's 95% interval; "
        "n: the fewer seeds of the two) at each delay, and whether it is larger at "
        f"k={KS[-1]} than at k={KS[0]}: gap(k={KS[-1]}) - gap(k={KS[0]}), Welch's t-test over the four cells "
        "against 0 (p, and corrected in the section's family). This tests the two ends only, not that the gap "
        "grows at every step: read the gap across k for that.",
        "",
        f"| task | dt | {head} | growth k={KS[0]} to {KS[-1]} | p | corrected p | gap(k={KS[-1]}) > gap(k={KS[0]}) |",
        "|---|---|" + "---|" * (len(KS) + 4),
    ] + lines


def swing_table(cells: Cells) -> list[str]:
    """How much each run's greedy team return still moves late in training (:data:`LATE_SWING`), per
    panel and variant: the mean over the runs at k=1..10 with its 95% t interval over those
    runs, and k=0's run alone. A final evaluation is one draw from that movement."""
    lines = []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            k0 = cells.values(LATE_SWING, task=task, dt=dt, k=0)
            cols = []
            for variant in ("DAMA", "MA"):
                runs = [x for k in KS for x in cells.values(LATE_SWING, task=task, dt=dt, k=k, variant=variant)]
                cols.append(fmt(t_interval(runs) if len(runs) >= MIN_SEEDS else None, len(runs)))
            if k0 or any(not c.startswith("(0 ") for c in cols):
                lines.append(
                    f"| {task} | {dt} | {fmt(t_interval(k0) if len(k0) >= MIN_SEEDS else None, len(k0))} | "
                    + " | ".join(cols)
                    + " |"
                )
    if not lines:
        return []
    return [
        "",
        "### How much a run's greedy return still moves late in training",
        "",
        "Not a claim of the paper: a measurement of how settled the runs are. Per run, the range (max - min) "
        f"of its greedy evaluations of team return (the YAML's evaluation episodes) during its last "
        f"{LATE_FRACTION:.0%} of env steps; per panel and variant, the mean over its runs at "
        f"k={KS[0]}..{KS[-1]} (n: runs) with the 95% t interval over those runs, and the "
        "k=0 runs' (one run per seed serves both variants). A run's final evaluation is one draw from this "
        "movement, so a wide range makes its cell's interval wide.",
        "",
        f"| task | dt | k=0 | DAMA, k={KS[0]}..{KS[-1]} | MA, k={KS[0]}..{KS[-1]} |",
        "|---|---|---|---|---|",
    ] + lines


SHORT_KS = (0, 1, 2)  # the delays where the paper itself sees MA keep up (Fig. 5c)
ALONG = (0.25, 0.5, 0.75, 1.0)  # points along a Fig. 5 run, as fractions of its env steps


def _along(cells: Cells, **labels) -> list[float | None]:
    """Seed means of the greedy team return (the curve's evaluations) at :data:`ALONG` of the
    selected runs' env steps (:func:`~reproduction.report.cells.curve_mean`)."""
    runs = [r for r in cells.records if all(r["trial"]["labels"].get(k) == v for k, v in labels.items())]
    total = max(r["env_steps"] for r in runs)
    return [curve_mean(cells, "eval_return", int(f * total), **labels) for f in ALONG]


def short_delays(cells: Cells) -> list[str]:
    """Where MA keeps up with DAMA: per panel the learning along training at k=0..2, and for each panel
    where MA ends above DAMA at k=1 or 2 (by the verdict rule) what the cells say about why: the cost
    of the delay to MA (k=0 against its k) and DAMA against MA at the same delay, which, as DAMA's
    input holds MA's, is not a cost of information."""
    rows, findings = [], []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            along = {}
            for k in SHORT_KS:
                for variant in (None,) if k == 0 else ("DAMA", "MA"):
                    labels = {"task": task, "dt": dt, "k": k, **({"variant": variant} if variant else {})}
                    final = cells.values("team_return", **labels)
                    if not final:
                        continue
                    along[k, variant] = _along(cells, **labels)
                    rows.append(
                        f"| {task} | {dt} | {k} | {variant or 'both'} | {len(final)} | "
                        + " | ".join("–" if m is None else f"{m:.2f}" for m in along[k, variant])
                        + f" | {np.mean(final):.2f} |"
                    )
            k0 = cells.ci("team_return", task=task, dt=dt, k=0)
            ma, dama = (
                {k: cells.ci("team_return", task=task, dt=dt, k=k, variant=v) for k in SHORT_KS[1:]}
                for v in ("MA", "DAMA")
            )
            panel = {"task": task, "dt": dt}
            behind = [
                k
                for k in ma
                if cells.verdict(
                    "team_return",
                    {**panel, "k": k, "variant": "MA"},
                    {**panel, "k": k, "variant": "DAMA"},
                    family=PAPER,
                )
                == "holds"
            ]
            if not behind or k0 is None:
                continue
            costs = {
                k: cells.verdict("team_return", {**panel, "k": 0}, {**panel, "k": k, "variant": "MA"}) for k in behind
            }
            cost = "; ".join(f"k=0 > k={k} MA: {v}" for k, v in costs.items())
            ends = ", ".join(f"k={k}: {dama[k][0]:.2f} against {ma[k][0]:.2f}" for k in behind)
            ahead = [
                k
                for k in behind
                if all(a is not None and b is not None and b > a for a, b in zip(along[k, "DAMA"], along[k, "MA"]))
            ]
            findings.append(
                f"**{task}, dt {dt} s: MA ends above DAMA at k={', '.join(map(str, behind))}.** MA's greedy return at "
                f"k=0 and there: {k0[0]:.2f}, "
                + ", ".join(f"{ma[k][0]:.2f}" for k in behind)
                + f" ({cost}): "
                + (
                    "so this much delay costs the delay-unaware policy no return that these seeds can tell. "
                    if all(v != "holds" for v in costs.values())
                    else "MA pays for the delay, yet less than DAMA. "
                )
                + "DAMA's "
                "input holds MA's observation and the pending actions, so the best DAMA policy at a delay is at least "
                f"as good as the best MA policy there; DAMA ending below MA at the same delay ({ends}) is therefore a "
                "cost of learning from the larger input at this budget, not of missing information"
                + (
                    f"; MA is ahead at every point along training at k={', '.join(map(str, ahead))} (the seed means "
                    "below)."
                    if ahead
                    else "."
                )
            )
    if not rows:
        return []
    head = " | ".join(f"{f:.0%}" for f in ALONG)
    return (
        [
            "",
            "### Short delays: where MA keeps up",
            "",
            "Not a claim of the paper: how DAMA and MA learn where the delay is short. Greedy team return along "
            "training at k=0..2 (the seed mean of each run's last evaluation at or before that fraction of its env "
            "steps; the YAML's evaluation episodes), and the final evaluation's seed mean "
            f"({FINAL_EVAL_EPISODES} episodes).",
            "",
        ]
        + [line for f in findings for line in (f, "")]
        + [f"| task | dt | k | variant | seeds | {head} | final |", "|---" * (len(ALONG) + 6) + "|"]
        + rows
    )


def _plot(cells: Cells, out: Path) -> Path | None:
    """Per panel: each variant's greedy team return along k (seed mean and 95% t interval), and below it
    the gap DAMA - MA with its interval (:func:`gap`)."""

    panels = [(task, dt) for task in ("communication", "navigation") for dt in (0.1, 0.2)]
    panels = [p for p in panels if cells.values("team_return", task=p[0], dt=p[1])]
    if not panels:
        return None
    fig, axes = pyplot().subplots(2, len(panels), figsize=(4.2 * len(panels), 6.2), squeeze=False)
    for col, (task, dt) in enumerate(panels):
        ax, gap_ax = axes[0][col], axes[1][col]
        means = {}
        for variant in ("DAMA", "MA"):
            ks, m, lo, hi = [], [], [], []
            for k in (0, *KS):
                v = cells.values("team_return", task=task, dt=dt, k=k, **({} if k == 0 else {"variant": variant}))
                if v:
                    c = t_interval(v) if len(v) >= MIN_SEEDS else (v[0], v[0], v[0])
                    ks.append(k), m.append(c[0]), lo.append(c[1]), hi.append(c[2])
            means[variant] = dict(zip(ks, m))
            ax.plot(ks, m, marker="o", label=variant)
            ax.fill_between(ks, lo, hi, alpha=0.2)
        ax.set_title(f"{task}, dt {dt} s", fontsize=9)
        ax.set_xlabel("action delay k (steps)")
        ax.set_ylabel("greedy team return")
        ax.legend(fontsize=7)
        ks = sorted(set(means["DAMA"]) & set(means["MA"]) - {0})
        gaps = [_interval(gap(cells, task, dt, (k,))[0]) for k in ks]
        heights = [means["DAMA"][k] - means["MA"][k] for k in ks]
        gap_ax.bar(ks, heights)
        with_ci = [(k, h, g) for k, h, g in zip(ks, heights, gaps) if g is not None]
        if with_ci:  # the gap's 95% interval, as in the report's gap table
            gap_ax.errorbar(
                [k for k, _, _ in with_ci],
                [h for _, h, _ in with_ci],
                yerr=[[h - g[1] for _, h, g in with_ci], [g[2] - h for _, h, g in with_ci]],
                fmt="none",
                ecolor="k",
                capsize=3,
                lw=1,
            )
        gap_ax.axhline(0, color="k", lw=0.5)
        gap_ax.set_xlabel("action delay k (steps)")
        gap_ax.set_ylabel("DAMA - MA (95% Welch CI)")
    return save(fig, out)


SECTION = Section(
    title="Fig. 5: delay sensitivity, DAMA vs MA",
    claims=claims,
    groups=(["task", "dt", "k", "variant"], ["team_return"]),
    analysis=lambda m: gap_table(m.cells) + swing_table(m.cells) + short_delays(m.cells),
    after_cells=lambda m: m.canvas.plotted("fig5", lambda out: _plot(m.cells, out)),
    views=tuple(
        View(
            name,
            "team_return",
            ("task", "dt", "k"),
            "variant",
            (("DAMA", "MA"),),
            reference="the panel's k=0 mean",
            reference_labels=lambda t: {"task": t["task"], "dt": t["dt"], "k": 0},
            where=where,
        )
        for name, where in (("Fig. 5, every delay", lambda t: t["k"] >= 1), ("Fig. 5, k >= 4", lambda t: t["k"] >= 4))
    ),
)
