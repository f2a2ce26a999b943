"""Ray Tune's result rows (``result.json``, one JSON object per training iteration) as we read them:
one row per iteration, and a greedy evaluation only in the iteration that ran it.

A trial resumed from a checkpoint logs again the iterations after that checkpoint: the later row of
an iteration wins. RLlib repeats the last evaluation's results in every row until the next
evaluation (and its lifetime episode counts do not survive a restore): a value counts only in the
iterations that evaluated.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

GREEDY_RETURN = ("evaluation", "env_runners", "episode_return_mean")
TRAINING_RETURN = ("env_runners", "episode_return_mean")
ENV_STEPS = ("env_runners", "num_env_steps_sampled_lifetime")


def get(row: Any, path: tuple[str, ...]) -> Any:
    """``row[path[0]][path[1]]...``, or None where a key is missing."""
    for key in path:
        if not isinstance(row, dict) or key not in row:
            return None
        row = row[key]
    return row


def one_per_iteration(rows: Iterable[dict]) -> list[dict]:
    """The rows in iteration order, the last one logged of each ``training_iteration``."""
    latest: dict[Any, dict] = {}
    for i, row in enumerate(rows):
        latest[row.get("training_iteration", f"row {i}")] = row
    return sorted(latest.values(), key=lambda r: r.get("training_iteration") or 0)


def read(result_file: str | Path) -> list[dict]:
    """The rows of a trial's ``result.json``, one per iteration (a torn last line is skipped, and so
    is a line that is not a JSON object).

    Raises:
        UnicodeDecodeError: for a file that is not UTF-8 text (not a result file).
    """
    rows = []
    for line in Path(result_file).read_bytes().decode("utf-8").splitlines():
        if line.strip():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line the trial was writing when it was killed
            if isinstance(row, dict):
                rows.append(row)
    return one_per_iteration(rows)


def env_steps(row: dict) -> float | None:
    steps = get(row, ENV_STEPS) or row.get("num_env_steps_sampled_lifetime")
    return None if steps is None else float(steps)


def training_return(row: dict) -> float | None:
    value = get(row, TRAINING_RETURN)
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


def fresh_greedy_return(row: dict, evaluation_interval: int | None) -> float | None:
    """The greedy-evaluation return of ``row`` if that evaluation ran in its iteration, else None.

    RLlib evaluates in iterations ``training_iteration % evaluation_interval == 0``; where the interval
    is unknown, an evaluation that ran is told by its runner-health entries (absent from repeats)."""
    value = get(row, GREEDY_RETURN)
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    if evaluation_interval:
        ran = row.get("training_iteration", 0) % int(evaluation_interval) == 0
    else:
        ran = "num_healthy_workers" in (row.get("evaluation") or {})
    return float(value) if ran else None


def greedy_points(rows: list[dict], evaluation_interval: int | None) -> list[tuple[float, float]]:
    """(env steps, greedy return) of every evaluation that ran, in order."""
    points = []
    for row in rows:
        value, steps = fresh_greedy_return(row, evaluation_interval), env_steps(row)
        if value is not None and steps is not None:
            points.append((steps, value))
    return points


def training_points(rows: list[dict]) -> list[tuple[float, float]]:
    """(env steps, training return) of every iteration that reported one."""
    points = []
    for row in rows:
        value, steps = training_return(row), env_steps(row)
        if value is not None and steps is not None:
            points.append((steps, value))
    return points
