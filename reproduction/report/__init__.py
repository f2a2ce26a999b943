"""``docs/reproduction.md``: the paper's claims against the campaigns' finished trials.

Each trial contributes one number per metric: its final greedy evaluation (100 episodes from a fixed
seed). A cell (e.g. navigation / DAMA) is summarised by the mean over its seeds and a 95% bootstrap
confidence interval of that mean (:func:`~rllib_damarl.analysis.stats.bootstrap_ci`: 10,000 resamples of
the seeds, percentile interval, fixed RNG seed, so the page is reproducible). A claim "A is better than
B" gets a verdict by :data:`VERDICT_RULE`; a claim against a number (e.g. "below 40%") compares A's
interval with it.

The modules: :mod:`.cells` (result files, metrics, cells), :mod:`.tables` (generic tables),
:mod:`.verdicts` (the rule, claims and their tables), :mod:`.plots` (what the plots share),
:mod:`.section` (what a campaign's section is made of), :mod:`.paper` (what the page quotes from the
paper), one module per campaign (:mod:`.fig4` with :mod:`.gradient_noise`, :mod:`.fig5`, :mod:`.table2`,
:mod:`.intersection`, :mod:`.delay_models`) and :mod:`.page`, which assembles them.
"""

from reproduction.report.cells import FAILED_RUN, LATE_SWING, Cells, load_results, metric
from reproduction.report.page import report
from reproduction.report.tables import cells_table, per_seed_table
from reproduction.report.verdicts import VERDICT_RULE, Claim, claim_in_words, claims_table, verdict, verdict_summary

__all__ = [
    "FAILED_RUN",
    "LATE_SWING",
    "VERDICT_RULE",
    "Cells",
    "Claim",
    "cells_table",
    "claim_in_words",
    "claims_table",
    "load_results",
    "metric",
    "per_seed_table",
    "report",
    "verdict",
    "verdict_summary",
]
