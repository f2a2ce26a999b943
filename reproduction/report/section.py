"""What a campaign's section of the page is made of: its title, claims and table of every cell, what
its claims are judged on, and the parts of its own that :func:`~reproduction.report.page.report`
puts in their places (each a function of the campaign's :class:`Measured` results)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from reproduction.report.aggregate_view import View
from reproduction.report.cells import Cells
from reproduction.report.plots import Canvas
from reproduction.report.verdicts import Claim


@dataclasses.dataclass(frozen=True)
class Measured:
    """A campaign's finished trials (``cells``), what its claims are judged on (``judged``: the trials
    themselves, or what was played from them), the checkout and where its plots go (each drawn once)."""

    cells: Cells
    judged: Cells
    root: Path
    canvas: Canvas


def _none(measured: Measured) -> list[str]:
    return []


def _the_trials(cells: Cells, root: Path) -> Cells:
    return cells


@dataclasses.dataclass(frozen=True)
class Section:
    """A campaign's section, in the page's order: ``intro`` (after the trials' counts and code), the
    claims (a summary, ``findings``, the claims table), ``analysis``, the table of every cell
    (``groups``: its label keys and metrics), then ``after_cells``."""

    title: str
    claims: Callable[[], list[Claim]]
    groups: tuple[list[str], list[str]]
    judged: Callable[[Cells, Path], Cells] = _the_trials  # (the trials' cells, root) -> what the claims judge
    claims_title: str = "What the paper claims"
    whose: str = "paper's claim"  # the claims table's first column
    intro: Callable[[Measured], list[str]] = _none
    findings: Callable[[Measured], list[str]] = _none
    analysis: Callable[[Measured], list[str]] = _none
    after_cells: Callable[[Measured], list[str]] = _none
    views: tuple[View, ...] = ()  # the aggregate view (rliable), after the analysis
