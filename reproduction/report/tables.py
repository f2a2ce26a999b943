"""The report's generic markdown tables: an interval as text, and cells of trials as rows (mean and
95% t interval per metric, or each seed's value)."""

from __future__ import annotations

from reproduction.report.cells import MIN_SEEDS, Cells, metric
from rllib_damarl.analysis.stats import t_interval


def fmt(ci: tuple[float, float, float] | None, n: int, scale: float = 1.0) -> str:
    """An interval as "mean [low, high] (n=N)" (x ``scale``), or "(N seeds)" for a cell without one."""
    if ci is None:
        return f"({n} seed{'s' if n != 1 else ''})"
    m, lo, hi = (x * scale for x in ci)
    return f"{m:.2f} [{lo:.2f}, {hi:.2f}] (n={n})"


def _row_order(key: tuple) -> tuple:
    """A table row's sort key: numbers in numeric order (k=2 before k=10), then text, then empty cells."""
    return tuple(
        (0, x, "")
        if isinstance(x, (int, float)) and not isinstance(x, bool)
        else (1, 0, str(x))
        if x is not None
        else (2, 0, "")
        for x in key
    )


def cells_table(cells: Cells, group_keys: list[str], metrics: list[str]) -> list[str]:
    rows: dict[tuple, None] = {}
    for r in cells.records:
        rows[tuple(r["trial"]["labels"].get(k) for k in group_keys)] = None
    lines = ["| " + " | ".join(group_keys + metrics) + " |", "|" + "---|" * (len(group_keys) + len(metrics))]
    for key in sorted(rows, key=_row_order):
        labels = dict(zip(group_keys, key))
        vals = []
        for m in metrics:
            v = cells.values(m, **labels)
            vals.append("–" if not v else fmt(t_interval(v), len(v)) if len(v) >= MIN_SEEDS else f"{v[0]:.2f} (n=1)")
        lines.append("| " + " | ".join(str(x) for x in key) + " | " + " | ".join(vals) + " |")
    return lines


def per_seed_table(cells: Cells, group_keys: list[str], metrics: list[str], scale: float = 100.0) -> list[str]:
    """Per cell, each metric's value per seed ("99 / 3 / 1", seeds in order, x ``scale``): where the
    seeds split into outcomes far apart, a mean and its interval alone hide it."""
    rows: dict[tuple, dict[int, dict]] = {}
    for r in cells.records:
        rows.setdefault(tuple(r["trial"]["labels"].get(k) for k in group_keys), {})[r["seed"]] = r
    lines = [
        "| " + " | ".join(group_keys + [f"{m} per seed" for m in metrics] + ["seeds"]) + " |",
        "|" + "---|" * (len(group_keys) + len(metrics) + 1),
    ]
    for key in sorted(rows, key=_row_order):
        by_seed = [rows[key][seed] for seed in sorted(rows[key])]
        vals = [
            " / ".join("–" if (v := metric(r, m)) is None else f"{v * scale:.0f}" for r in by_seed) for m in metrics
        ]
        lines.append(
            "| "
            + " | ".join(str(x) for x in key)
            + " | "
            + " | ".join(vals)
            + f" | {', '.join(str(seed) for seed in sorted(rows[key]))} |"
        )
    return lines
