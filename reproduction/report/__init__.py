"""``docs/reproduction.md``: the paper's claims against the campaigns' finished trials.

Each trial contributes one number per metric: its final greedy evaluation (100 episodes from a fixed
seed). A cell (e.g. navigation / DAMA) is summarised by the mean over its seeds and Student's t 95%
interval of that mean. A claim "A is better than B" (or than a number) is a test (:mod:`.comparisons`:
Welch's t, one-sample t, Fisher's exact test), corrected with every other comparison of its campaign's
section (Holm-Bonferroni); :data:`VERDICT_RULE` says how its verdict follows.

The modules: :mod:`.cells` (result files, metrics, cells), :mod:`.tables` (generic tables),
:mod:`.comparisons` (tests and the family), :mod:`.verdicts` (the rule, claims and their tables),
:mod:`.aggregate` (rliable), :mod:`.plots` (what the plots share),
:mod:`.section` (what a campaign's section is made of), :mod:`.paper` (what the page quotes from the
paper), one module per campaign (:mod:`.fig4` with :mod:`.gradient_noise`, :mod:`.fig5`, :mod:`.table2`,
:mod:`.intersection`, :mod:`.delay_models`) and :mod:`.page`, which assembles them.
"""

from reproduction.report.cells import FAILED_RUN, LATE_SWING, Cells, load_results, metric
from reproduction.report.comparisons import Comparison, Family, compare, decide, holm
from reproduction.report.page import report
from reproduction.report.tables import cells_table, per_seed_table
from reproduction.report.verdicts import VERDICT_RULE, Claim, claim_in_words, claims_table, verdict_summary

__all__ = [
    "FAILED_RUN",
    "LATE_SWING",
    "VERDICT_RULE",
    "Cells",
    "Comparison",
    "Family",
    "compare",
    "decide",
    "holm",
    "Claim",
    "cells_table",
    "claim_in_words",
    "claims_table",
    "load_results",
    "metric",
    "per_seed_table",
    "report",
    "verdict_summary",
]
