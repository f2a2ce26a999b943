"""Beyond the paper, the ``delay-models`` campaign: navigation trained under delay models and tested
under other delays; our hypotheses about them, the table of training x test delay, and its plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reproduction.baselines import test_delay_key
from reproduction.delay_tests import delay_test_records
from reproduction.report.aggregate_view import View
from reproduction.report.cells import MIN_SEEDS, Cells
from reproduction.report.plots import save
from reproduction.report.section import Section
from reproduction.report.tables import fmt
from reproduction.report.verdicts import Claim
from reproduction.trials import FINAL_EVAL_EPISODES, FINAL_EVAL_SEED
from rllib_damarl.analysis.plotting import pyplot
from rllib_damarl.analysis.stats import t_interval

DM_RANDOM, DM_K2, DM_CONS, DM_OBS, DM_MA = (
    "DAMA random k in [0, 4]",
    "DAMA k=2",
    "DAMA conservative [0, 4]",
    "DAMA random k in [0, 4], observe_delay",
    "MA k=2",
)
DM_ROBUST = "training under random delays buys robustness to test delays other than the training delay"
DM_COST = "the price: at the constant delay it was trained for, the constant run is better"
DM_CONS_Q = "the conservative buffer makes per-step jitter harmless (it runs k=4 whatever is drawn)"
DM_OBS_Q = "observe_delay helps where the delay varies by episode (the state is Markov again)"
DM_AWARE = "delay awareness pays at the training delay (Fig. 4's claim, at k=2)"


def claims() -> list[Claim]:
    """Our hypotheses for the delay-models campaign (not the paper's)."""

    def cell(training, test):
        return {"training delay": training, "test delay": test}

    out = [
        Claim(DM_ROBUST, f"test delay {d}", "team_return", cell(DM_RANDOM, d), cell(DM_K2, d))
        for d in ("0", "4", "episode:0-4", "random:0-4")
    ]
    out.append(Claim(DM_COST, "test delay 2", "team_return", cell(DM_K2, "2"), cell(DM_RANDOM, "2")))
    out.append(
        Claim(DM_CONS_Q, "test delay random:0-4", "team_return", cell(DM_CONS, "random:0-4"), cell(DM_K2, "random:0-4"))
    )
    out += [
        Claim(DM_OBS_Q, f"test delay {d}", "team_return", cell(DM_OBS, d), cell(DM_RANDOM, d))
        for d in ("episode:0-4", "random:0-4")
    ]
    out.append(Claim(DM_AWARE, "test delay 2", "team_return", cell(DM_K2, "2"), cell(DM_MA, "2")))
    return out


def table(tested: Cells) -> list[str]:
    """Training delay x test delay: the greedy team return, mean [95% CI] over the seeds."""
    tests = list(dict.fromkeys(r["trial"]["labels"]["test delay"] for r in tested.records))
    if not tests:
        return []
    trained = list(dict.fromkeys(r["trial"]["labels"]["training delay"] for r in tested.records))
    lines = [
        "",
        f"Greedy team return under each test delay (rows: how the run was trained; mean [95% t interval] over "
        f"the seeds, each seed's value its mean over {FINAL_EVAL_EPISODES} episodes from seed "
        f"{FINAL_EVAL_SEED}; 'episode:0-4' is a per-episode random delay, 'random:0-4' per step):",
        "",
        "| training delay | " + " | ".join(tests) + " |",
        "|---|" + "---|" * len(tests),
    ]
    for label in trained:
        row = []
        for d in tests:
            v = tested.values("team_return", **{"training delay": label, "test delay": d})
            row.append(fmt(t_interval(v) if len(v) >= MIN_SEEDS else None, len(v)) if v else "–")
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    return lines


def _plot(tested: Cells, out: Path) -> Path | None:
    """Greedy team return against the test delay per training delay: the seed mean and 95% interval."""
    tests = list(dict.fromkeys(r["trial"]["labels"]["test delay"] for r in tested.records))
    if not tests:
        return None
    fig, ax = pyplot().subplots(figsize=(7, 4))
    x = np.arange(len(tests))
    for label in dict.fromkeys(r["trial"]["labels"]["training delay"] for r in tested.records):
        cis = [
            t_interval(v) if len(v) >= MIN_SEEDS else (np.mean(v) if v else np.nan, np.nan, np.nan)
            for v in (tested.values("team_return", **{"training delay": label, "test delay": d}) for d in tests)
        ]
        ax.plot(x, [c[0] for c in cis], marker="o", label=label)
        ax.fill_between(x, [c[1] for c in cis], [c[2] for c in cis], alpha=0.15)
    ax.set_xticks(x, tests, rotation=30)
    ax.set_xlabel("test action delay (steps)")
    ax.set_ylabel("greedy team return")
    ax.set_title("cooperative navigation, dt 0.2 s", fontsize=9)
    ax.legend(fontsize=7)
    return save(fig, out)


def _judged(cells: Cells, root: Path) -> Cells:
    """The claims judge the runs under the test delays (one record per run and test delay)."""
    return Cells(delay_test_records(root), families=cells.families, scope="delay tests")


SECTION = Section(
    title="Beyond the paper: training under random delays, tested under others",
    claims=claims,
    groups=(["training delay"], ["team_return"]),
    judged=_judged,
    claims_title="Our hypotheses",
    whose="hypothesis",
    intro=lambda m: [
        "",
        "Not a claim of the paper: what the delay models of this plugin are for (see "
        "`tuned_examples/delay_models.yaml`: 200k env steps per run, a third of our "
        "Fig. 4/5 budget). The claims below are our hypotheses, judged by the same rule.",
    ],
    analysis=lambda m: table(m.judged) + m.canvas.plotted("delay-models", lambda out: _plot(m.judged, out)),
    views=(
        View(
            "Delay models, under every test delay",
            "team_return",
            ("test delay",),
            "training delay",
            (
                ("DAMA random k in [0, 4]", "DAMA k=2"),
                ("DAMA random k in [0, 4], observe_delay", "DAMA random k in [0, 4]"),
                ("DAMA conservative [0, 4]", "DAMA random k in [0, 4]"),
                ("DAMA k=2", "MA k=2"),
            ),
            judged=True,
            random_key=lambda task: test_delay_key(task["test delay"]),
        ),
    ),
)
