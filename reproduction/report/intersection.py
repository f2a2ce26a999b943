"""The unsignalized intersection (the paper's Section V-B): its settings, the paper's claims per
algorithm and delay, each seed's outcomes, and how often each variant's runs fail (our hypothesis)."""

from __future__ import annotations

from reproduction.report.aggregate_view import View
from reproduction.report.cells import FAILED_BELOW, FAILED_RUN, Cells
from reproduction.report.paper import INT_MA40, INT_MA40_DELAY_S, INT_MA40_SUCCESS_BELOW, INT_QUOTE
from reproduction.report.section import Measured, Section
from reproduction.report.tables import per_seed_table
from reproduction.report.verdicts import Claim, claims_table

INT_SETTINGS = (
    "Settings: `tuned_examples/intersection.yaml` (150k env steps; `docs/results.md` gives the study "
    "behind it). It keeps the paper preset's networks, learning rates, tau and batch, and departs from the paper "
    "where the study found it necessary on this task: decisions at 5 Hz, a clock in the observation, the time-out as "
    "a terminal failure (reward -1), gamma 0.99, one update per 10 env steps, exploration 0.4 annealed to a floor "
    'of 0.2. The reproduction rows ("paper (single critics)") turn off TD3\'s additions (`twin_q: false`, '
    "`target_action_noise: 0`), the extension rows keep them, and the control is MA with twin critics and no "
    "target smoothing. The study's runs ran at older code, whose random stream differs (fused Adam, the learner's own "
    "target-smoothing noise): they are other draws of the same settings, not these trials (`docs/results.md`, "
    '"Which code the reproduction campaigns ran").'
)


def claims() -> list[Claim]:
    out = []
    for algorithm in ("paper (single critics)", "TD3 extension"):
        for delay in (0.4, 0.8):
            cell = {"algorithm": algorithm, "delay_s": delay}
            out.append(
                Claim(
                    INT_QUOTE,
                    f"{algorithm}, {delay} s",
                    "success_rate",
                    {**cell, "variant": "DAMA"},
                    {**cell, "variant": "MA"},
                )
            )
            out.append(
                Claim(
                    INT_QUOTE,
                    f"{algorithm}, {delay} s",
                    "crash_rate",
                    {**cell, "variant": "DAMA"},
                    {**cell, "variant": "MA"},
                    higher_is_better=False,
                )
            )
        out.append(
            Claim(
                INT_MA40,
                f"{algorithm}, {INT_MA40_DELAY_S} s",
                "success_rate",
                {"algorithm": algorithm, "delay_s": INT_MA40_DELAY_S, "variant": "MA"},
                INT_MA40_SUCCESS_BELOW,
                higher_is_better=False,
            )
        )
    control = {"algorithm": "control: twin critics, no smoothing", "variant": "MA"}
    for delay in (0.4, 0.8):
        out.append(
            Claim(
                INT_QUOTE + " (against the control)",
                f"{delay} s: TD3 DAMA vs MA + twin critics",
                "success_rate",
                {"algorithm": "TD3 extension", "delay_s": delay, "variant": "DAMA"},
                {**control, "delay_s": delay},
            )
        )
    return out


INT_FAILED = (
    "**How often a run fails** (our hypothesis, formed after the first seeds, not the paper's claim). "
    "The seeds' outcomes split: most runs end above 90% success and some end stuck (vehicles that "
    "never cross) or crashing, so a mean over five seeds mostly counts the failed runs and its interval "
    "is wide. This table compares how often runs fail: a run fails when its greedy success rate ends below "
    f"{FAILED_BELOW:.0%}; the fraction of failed runs is pooled over both delays (and, in the last rows, "
    "over the algorithms: every delay-aware run against every delay-unaware one, the control included). "
    "The interval of a fraction of runs is the exact binomial (Clopper-Pearson) 95% interval, and the test "
    "Fisher's exact test of the two counts, in the campaign's family like every other comparison."
)


def failure_claims() -> list[Claim]:
    """DAMA's runs fail less often than MA's: per algorithm over both delays (TD3 also against the
    control), then over every algorithm per delay and over both."""
    quote = "delay-aware runs fail less often"
    out = [
        Claim(
            quote,
            f"{algorithm}, 0.4 and 0.8 s",
            FAILED_RUN,
            {"algorithm": algorithm, "variant": "DAMA"},
            {"algorithm": algorithm, "variant": "MA"},
            higher_is_better=False,
        )
        for algorithm in ("paper (single critics)", "TD3 extension")
    ]
    out.append(
        Claim(
            quote,
            "TD3 DAMA vs MA + twin critics, 0.4 and 0.8 s",
            FAILED_RUN,
            {"algorithm": "TD3 extension", "variant": "DAMA"},
            {"algorithm": "control: twin critics, no smoothing", "variant": "MA"},
            higher_is_better=False,
        )
    )
    for delay in (0.4, 0.8):
        out.append(
            Claim(
                quote,
                f"every algorithm, {delay} s",
                FAILED_RUN,
                {"delay_s": delay, "variant": "DAMA"},
                {"delay_s": delay, "variant": "MA"},
                higher_is_better=False,
            )
        )
    out.append(
        Claim(
            quote,
            "every algorithm, 0.4 and 0.8 s",
            FAILED_RUN,
            {"variant": "DAMA"},
            {"variant": "MA"},
            higher_is_better=False,
        )
    )
    return out


def failure_counts_line(cells: Cells, claims: list[Claim]) -> str:
    """The failed-run claims as counts (their tests are in the table above)."""
    parts = []
    for c in claims:
        a, b = cells.values(c.metric, **c.a), cells.values(c.metric, **c.b)
        if a and b:
            parts.append(f"{c.row}: {int(sum(a))} of {len(a)} against {int(sum(b))} of {len(b)}")
    return ("Failed runs, A against B: " + "; ".join(parts) + ".") if parts else ""


GROUPS = (["algorithm", "delay_s", "variant"], ["success_rate", "crash_rate", "stuck_rate"])


def _per_seed_and_failures(m: Measured) -> list[str]:
    """Its outcomes split by seed (a run succeeds, or it ends stuck): each seed's, then how often runs fail."""
    failed = failure_claims()
    return (
        ["", "Per seed (% of the 100 test episodes):", ""]
        + per_seed_table(m.cells, *GROUPS)
        + ["", INT_FAILED, ""]
        + claims_table(m.cells, failed, "hypothesis (ours)")
        + ["", failure_counts_line(m.cells, failed)]
    )


SECTION = Section(
    title="The unsignalized intersection",
    claims=claims,
    groups=GROUPS,
    intro=lambda m: ["", INT_SETTINGS],
    after_cells=_per_seed_and_failures,
    views=(
        View(
            "The intersection, success rate",
            "success_rate",
            ("algorithm", "delay_s"),
            "variant",
            (("DAMA", "MA"),),
            reference="1, every test episode a success",
            reference_value=1.0,
            where=lambda t: t["algorithm"] != "control: twin critics, no smoothing",
        ),
    ),
)
