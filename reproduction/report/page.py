"""The page, ``docs/reproduction.md``: the verdict rule and settings, the campaigns' counts, then each
campaign's section (:data:`SECTIONS`), assembled in the same frame for all."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reproduction.records import ROOT
from reproduction.report import dama_ppo, delay_models, fig4, fig5, intersection, table2
from reproduction.report.aggregate_view import section_lines
from reproduction.report.cells import Cells, load_results
from reproduction.report.comparisons import OURS, PAPER, Family
from reproduction.report.paper import EPISODE_STEPS, EPISODES, PRESET, TABLE2_EPISODES
from reproduction.report.plots import Canvas
from reproduction.report.section import Measured, Section
from reproduction.report.tables import cells_table
from reproduction.report.verdicts import VERDICT_RULE, claims_table, prose_comparisons_table, verdict_summary
from reproduction.trials import CAMPAIGNS, FINAL_EVAL_EPISODES, FINAL_EVAL_SEED, trials

SEEDS_NOT_BITS = (
    "**Seeds, not bit-identity, carry the claims.** A trial trains bit for bit alike when it is run again "
    "on the same machine at the same code (checked for one Fig. 5 and one Table II trial at `caf866a` against "
    "their own commits), but on another machine it drifts apart from its first updates on (the CPU and the "
    "instruction set torch dispatches to round differently): Fig. 5's `navigation-dt0.1-MA-k1-s0` ended at "
    "-38.87 on one kernel build and -38.77 on two others; Table II's `predator-prey-0.2s-DAMA-s0` at 0.83 and "
    "2.14 touches per episode (`docs/data/reruns/`). So a claim here is about the distribution over seeds: "
    "a trial's number is one draw from its cell, and the same seed on another machine is another draw."
)

SECTIONS: dict[str, Section] = {
    "fig4": fig4.SECTION,
    "fig5": fig5.SECTION,
    "table2": table2.SECTION,
    "intersection": intersection.SECTION,
    "delay-models": delay_models.SECTION,
    "dama-ppo": dama_ppo.SECTION,
}


def code_line(records: list[dict]) -> str:
    """The commits the trials ran at, with how many each (first seen first); a trial run from a
    checkout with uncommitted changes to the package is marked; and how many continued from a
    resume point (the same numbers as a run that never stopped)."""
    counts: dict[str, int] = {}
    for r in records:
        git = r.get("git") or {}
        name = f"`{(git.get('commit') or 'unknown')[:7]}`" + (" with uncommitted changes" if git.get("dirty") else "")
        counts[name] = counts.get(name, 0) + 1
    line = ", ".join(f"{name} ({n} trial{'s' if n != 1 else ''})" for name, n in counts.items())
    resumed = sum(bool(r.get("resumed")) for r in records)
    return line + (
        f"; {resumed} trial{'s' if resumed != 1 else ''} continued from resume points, bit for bit" if resumed else ""
    )


def section(campaign: str, records: list[dict], root: Path, img_dir: Path) -> list[str]:
    """The campaign's section of the page, from its finished trials' records."""
    spec = SECTIONS[campaign]
    lines = ["", f"## {spec.title}", ""]
    if not records:
        return lines + [f"No finished trials yet (`python -m reproduction run {campaign}`)."]
    wall = [r["wall_s"] for r in records]
    lines.append(
        f"{len(records)} of {len(trials(campaign))} trials finished; wall time per trial "
        f"{np.mean(wall) / 60:.0f} min on average (min {min(wall) / 60:.0f}, max {max(wall) / 60:.0f})."
    )
    lines.append(f"Code: {code_line(records)} (`docs/results.md` says what changed between commits).")
    views = _views(campaign, spec, Cells(records), root, img_dir)  # no verdicts: drawn once
    families, canvas = {PAPER: Family(), OURS: Family()}, Canvas(img_dir)
    for _ in range(MAX_RENDERINGS):  # until the comparisons asked for are the families they were corrected in
        body = _body(spec, Cells(records, families), root, canvas, views)
        if all([f.settle() for f in families.values()]):
            break
    else:  # its verdicts would come from a family other than the comparisons it asks for
        raise RuntimeError(
            f"{campaign}: the comparisons its section asks for did not settle in {MAX_RENDERINGS} renderings"
        )
    return lines + body


MAX_RENDERINGS = 8


def _views(campaign: str, spec: Section, cells: Cells, root: Path, img_dir: Path) -> list[str]:
    """The campaign's aggregate view (its own numbers: no verdict, no family)."""
    judged = spec.judged(cells, root)
    return section_lines([(judged if v.judged else cells, v) for v in spec.views], campaign, root, img_dir)


def _body(spec: Section, cells: Cells, root: Path, canvas: Canvas, views: list[str]) -> list[str]:
    m = Measured(cells=cells, judged=spec.judged(cells, root), root=root, canvas=canvas)
    lines = spec.intro(m)
    claims = spec.claims()
    if claims and m.judged.records:
        lines += (
            ["", f"### {spec.claims_title}, and what we measure", ""]
            + verdict_summary(m.judged, claims, spec.whose)
            + [""]
        )
        lines += spec.findings(m) + claims_table(m.judged, claims, spec.whose)
    lines += spec.analysis(m)
    lines += views
    keys, metrics = spec.groups
    lines += ["", "### Every cell (each trial's own final evaluation)", ""] + cells_table(cells, keys, metrics)
    lines += spec.after_cells(m)
    for name, family in cells.families.items():
        lines += prose_comparisons_table(family, name)
    sizes = "; ".join(f"{name}: {f.size} comparisons" for name, f in cells.families.items() if f.size)
    if not sizes:
        return lines + ["", "Families of this section: none yet (no comparison has its cells' seeds)."]
    return lines + ["", f"Families of this section, each corrected together (Holm): {sizes}."]


def report(root: Path = ROOT, out: Path | None = None) -> Path:
    """Writes ``docs/reproduction.md`` (and its plots under ``docs/img/reproduction/``)."""
    out = out or root / "docs" / "reproduction.md"
    img_dir = root / "docs" / "img" / "reproduction"
    lines = [
        "# Reproducing the paper",
        "",
        "Generated by `python -m reproduction report` from the result files under `docs/data/reproduction/` "
        "(one per finished trial: config, seed, learning curve, final greedy evaluation, wall time, git "
        "commit); do not edit by hand. `python -m reproduction status NAME` lists what is still running or "
        "pending.",
        "",
        "**Verdict rule.** " + VERDICT_RULE,
        "",
        "**Settings** (the YAML headers in `tuned_examples/` hold the rest): "
        f"the paper preset of the authors' code ({PRESET}); Fig. 4 and 5: {EPISODES:,} episodes of {EPISODE_STEPS} "
        f"steps ({EPISODES * EPISODE_STEPS // 1000}k env steps, our budget: the paper's text gives none for them); "
        f"Table II the paper's {TABLE2_EPISODES:,} episodes; the intersection its YAML's 150k env steps, the delay "
        "models 200k; every trial's final policy evaluated greedily on "
        f"{FINAL_EVAL_EPISODES} episodes seeded {FINAL_EVAL_SEED}, {FINAL_EVAL_SEED}+1, ... (the same for all "
        "trials); explicit seeds 0..S-1.",
        "",
        SEEDS_NOT_BITS,
        "",
        "| campaign | trials defined | finished |",
        "|---|---|---|",
    ]
    sections = []
    for campaign in CAMPAIGNS:
        records = load_results(campaign, root)
        lines.append(f"| {campaign} | {len(trials(campaign))} | {len(records)} |")
        sections += section(campaign, records, root, img_dir)
    out.write_text("\n".join(lines + sections) + "\n")
    return out
