"""Where a campaign stands: finished, running and pending trials per cell, and how long the unfinished
ones will take, estimated from the wall times of the finished ones (also what a time limit goes by)."""

from __future__ import annotations

from pathlib import Path

from reproduction.markers import is_running
from reproduction.records import ROOT, is_finished, read_result
from reproduction.resume import resume_progress
from reproduction.trials import Trial, trials


def finished_wall_times(campaign: str, root: Path) -> dict[str, list[float]]:
    """experiment -> the wall times of its finished trials."""
    out: dict[str, list[float]] = {}
    for t in trials(campaign):
        record = read_result(t, root)
        if record is not None:
            out.setdefault(t.experiment, []).append(record["wall_s"])
    return out


def time_left_s(trial: Trial, walls: dict[str, list[float]], progress: dict | None) -> float | None:
    """The wall time an unfinished trial will take: the mean of the finished trials of its
    experiment (else of all), less what its resume point has done; None before the first."""
    every = [w for ws in walls.values() for w in ws]
    if not every:
        return None
    ws = walls.get(trial.experiment) or every
    return max(sum(ws) / len(ws) - (float(progress["wall_s"]) if progress else 0.0), 0.0)


def status(campaign: str, root: Path = ROOT) -> dict:
    """Per cell: finished, running and pending trials (``resumable``: pending ones with a resume
    point); overall counts and wall time, and the wall time the unfinished trials will take
    (``remaining_trial_s``, by :func:`time_left_s`; None before the first finished trial)."""
    cells: dict[str, dict] = {}
    walls = finished_wall_times(campaign, root)
    left: list[float | None] = []
    for t in trials(campaign):
        cell = cells.setdefault(
            " / ".join(f"{k}={v}" for k, v in t.labels.items()),
            {"finished": 0, "running": 0, "pending": 0, "resumable": 0},
        )
        if is_finished(t, root):
            cell["finished"] += 1
            continue
        progress = resume_progress(t, root)
        if is_running(t, root):
            cell["running"] += 1
        else:
            cell["pending"] += 1
            cell["resumable"] += progress is not None
        left.append(time_left_s(t, walls, progress))
    total = {k: sum(c[k] for c in cells.values()) for k in ("finished", "running", "pending", "resumable")}
    every = [w for ws in walls.values() for w in ws]
    mean = sum(every) / len(every) if every else None
    return {
        "campaign": campaign,
        "cells": cells,
        **total,
        "mean_trial_wall_s": round(mean, 1) if mean is not None else None,
        "remaining_trial_s": round(sum(left), 1) if mean is not None else None,
    }
