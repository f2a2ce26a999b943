"""A campaign's aggregate view: its cells as tasks x runs for :mod:`reproduction.report.aggregate`
(rliable), the probabilities of improvement of the variant pairs the paper compares, the IQM of each
variant's normalized score, and a performance-profile plot.

A *task* is a cell without its variant label (:attr:`View.task_keys`); a variant's runs in a task
are its trials there (for Table II's cross-play, its predators' runs, each the mean over the prey's
runs). Every task contributes as many runs as the fewest any included (task, variant) has, its first
ones by seed. The normalized score of a run is ``(x - random) / (reference - random)`` with the task's
random policy (``docs/data/reproduction/random_policy.json``, :mod:`reproduction.baselines`: that of
the task's first trial's world, or the baseline :attr:`View.random_key` names) and the reference
:attr:`View.reference` names.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from reproduction.baselines import as_record, load_baselines
from reproduction.report import aggregate
from reproduction.report.cells import Cells, metric


@dataclasses.dataclass(frozen=True)
class View:
    """What a campaign aggregates (see the module docstring)."""

    name: str  # the plot's file name and the view's title in the page
    metric: str
    task_keys: tuple[str, ...]
    variant_key: str
    pairs: tuple[tuple[str, str], ...]  # (X, Y): P(X > Y)
    reference: str = "the task's best variant mean"  # what a normalized score of 1 is, in words
    reference_labels: Callable[[dict], dict] | None = None  # task -> the labels of the cell whose mean it is
    reference_value: float | None = None  # or a fixed number (e.g. a success rate of 1)
    where: Callable[[dict], bool] = lambda task: True  # which tasks are included
    judged: bool = False  # aggregate what the claims judge (cross-play pairs, delay tests), not the trials
    scope_note: str = ""
    random_key: Callable[[dict], str] | None = None  # task -> its random policy's baseline key (default: a trial's)


# Said of a view whose tasks have fewer runs than the paper's 5 seeds.
NOMINAL = ", so its intervals are nominal 95%: a bootstrap of so few runs a task covers less"


def _tasks(cells: Cells, view: View) -> list[dict]:
    tasks = {}
    for r in cells.records:
        labels = r["trial"]["labels"]
        if view.variant_key in labels and all(k in labels for k in view.task_keys):
            task = {k: labels[k] for k in view.task_keys}
            if view.where(task):
                tasks[tuple(sorted(task.items()))] = task
    return [tasks[k] for k in sorted(tasks, key=str)]


def _runs(cells: Cells, view: View, task: dict, variant: str) -> list[float]:
    labels = {**task, view.variant_key: variant}
    if cells.records and all("pair" in r for r in cells.records):
        return cells.units(view.metric, 0, **labels)  # each predators' run over the prey's runs
    chosen = sorted(
        (r for r in cells.records if all(r["trial"]["labels"].get(k) == v for k, v in labels.items())),
        key=lambda r: (r.get("seed", 0), str(r["trial"].get("name", ""))),
    )
    return [v for r in chosen if (v := metric(r, view.metric)) is not None]


def _random(cells: Cells, baselines: dict, view: View, task: dict) -> float | None:
    if view.random_key is not None:
        key = view.random_key(task)
        return metric(as_record(key, baselines[key]), view.metric) if key in baselines else None
    for r in cells.records:
        if all(r["trial"]["labels"].get(k) == v for k, v in task.items()):
            names = [r["trial"].get("name")] if "pair" not in r else [r["pair"][0]]
            for name in names:
                if name in baselines:
                    return metric(as_record(name, baselines[name]), view.metric)
    return None


def aggregate_lines(cells: Cells, view: View, campaign: str, root: Path, img_dir: Path) -> list[str]:
    """The view's lines for the page (empty until every included task has two runs of each variant)."""
    variants = list(dict.fromkeys(v for pair in view.pairs for v in pair))
    tasks = _tasks(cells, view)
    runs = {(i, v): _runs(cells, view, t, v) for i, t in enumerate(tasks) for v in variants}
    if not tasks or min(map(len, runs.values())) < 2:
        return []
    m = min(map(len, runs.values()))
    scores = {v: np.array([runs[i, v][:m] for i in range(len(tasks))]).T for v in variants}  # (runs, tasks)
    lines = [
        "",
        f"**{view.name}** ({len(tasks)} task{'s' if len(tasks) != 1 else ''}: the cells without their "
        f"{view.variant_key}"
        f"{', ' + view.scope_note if view.scope_note else ''}; {m} runs each"
        f"{NOMINAL if m < 5 else ''}): "
        + "; ".join(
            f"P({x} > {y}) = {aggregate.probability_of_improvement(scores[x], scores[y])}" for x, y in view.pairs
        )
        + ".",
    ]
    baselines = load_baselines(campaign, root)
    randoms = [_random(cells, baselines, view, t) for t in tasks]
    if None in randoms:
        return lines
    refs = []
    for t in tasks:
        if view.reference_value is not None:
            refs.append(view.reference_value)
        elif view.reference_labels is not None:
            ref = cells.values(view.metric, **view.reference_labels(t))
            refs.append(float(np.mean(ref)) if ref else None)
        else:
            refs.append(max(float(np.mean(runs[tasks.index(t), v])) for v in variants))
    if None in refs:
        return lines
    normalized = {
        v: np.column_stack([aggregate.normalized(s[:, i], randoms[i], refs[i]) for i in range(len(tasks))])
        for v, s in scores.items()
    }
    lines[-1] += (
        " IQM of the normalized score ((x - random policy) / ("
        + view.reference
        + " - random policy), per task): "
        + "; ".join(f"{v} {aggregate.iqm(normalized[v])}" for v in variants)
        + "."
    )
    img_dir.mkdir(parents=True, exist_ok=True)
    file = "profiles-" + re.sub(r"[^a-z0-9]+", "-", view.name.lower().replace(">=", "ge")).strip("-") + ".png"
    aggregate.performance_profiles(normalized, img_dir / file, "normalized score tau")
    return lines + ["", f"![{view.name}: performance profiles](img/reproduction/{file})"]


AGGREGATE_INTRO = (
    "**The aggregate view** (rliable, Agarwal et al. 2021): where single cells of 3-5 seeds cannot decide, "
    "many cells together can. P(X > Y) is the chance that a run of X scores above a run of Y in the same "
    "task (ties count half), averaged over tasks; its interval and the IQM's are stratified-bootstrap 95% "
    f"intervals ({aggregate.REPS:,} resamples of the runs within each task). The IQM is the mean of the middle "
    "half of all runs' normalized scores; the performance profile is the fraction of runs above each score."
)


def section_lines(views: list[tuple[Cells, View]], campaign: str, root: Path, img_dir: Path) -> list[str]:
    """The aggregate subsection of a campaign's section, each view over its cells (empty if no view
    has enough runs)."""
    body = [line for cells, view in views for line in aggregate_lines(cells, view, campaign, root, img_dir)]
    return ["", "### The aggregate view", "", AGGREGATE_INTRO] + body if body else []
