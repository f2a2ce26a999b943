"""The numbers the report is made of: the result files of the trials a campaign still defines, each
trial's metrics (its final greedy evaluation, or one read from its learning curve), and cells of trials
grouped by label: a cell's mean and interval, and the test of one cell against another."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from reproduction.records import ROOT, read_json, results_dir
from reproduction.report.comparisons import MIN_SEEDS, OURS, PAPER, Comparison, Family, compare
from reproduction.trials import trials
from rllib_damarl.analysis.stats import binomial_ci, bootstrap_crossed_ci, t_interval

FAILED_RUN, FAILED_BELOW = "failed_run", 0.5  # a run whose greedy success rate ends below 50%
LATE_SWING, LATE_FRACTION = "late_swing", 0.4  # how far a run's greedy return moves in its last 40%


def load_results(campaign: str, root: Path = ROOT) -> list[dict]:
    """The campaign's result files that belong to a trial it defines (with the same overrides); other
    files beside them (Table II's cross-play) are not trial results."""
    defined = {t.name: t for t in trials(campaign)}
    out = []
    for path in sorted(results_dir(campaign, root).glob("*.json")):
        if path.stem not in defined:
            continue
        record = read_json(path)
        if record is None:  # torn: warned, not counted
            continue
        trial = defined.get(record["trial"]["name"])
        if trial is None or record["trial"]["overrides"] != trial.overrides:
            continue  # a trial no longer in the campaign (or redefined): not counted
        out.append(record)
    return out


def metric(record: dict, name: str) -> float | None:
    """A trial's final greedy-evaluation mean of ``name``: ``team_return``, a task metric,
    ``predator_return`` (the predators' summed returns, predator-prey) or :data:`FAILED_RUN` (1 when
    the run's success rate is below :data:`FAILED_BELOW`, else 0: its mean over seeds is the fraction
    of failed runs) or :data:`LATE_SWING` (not a final value: the range, max - min, of the run's greedy
    evaluations of team return during training (the curve's, not the final evaluation) in its last
    :data:`LATE_FRACTION` of env steps; ``None`` with fewer than 2 of them)."""
    if name == LATE_SWING:
        start = (1 - LATE_FRACTION) * record["env_steps"]
        late = [p["eval_return"] for p in record.get("curve", []) if "eval_return" in p and p["env_steps"] >= start]
        return float(max(late) - min(late)) if len(late) >= 2 else None
    final = record["final_eval"]
    if name == "predator_return":
        returns = final.get("agent_returns", {})
        predators = [v["mean"] for aid, v in returns.items() if aid.startswith("adversary")]
        return float(sum(predators)) if predators else None
    if name == FAILED_RUN:
        success = final.get("success_rate")
        return None if success is None else float(success["mean"] < FAILED_BELOW)
    v = final.get(name)
    return None if v is None else float(v["mean"])


@dataclasses.dataclass
class Cells:
    """Final metric values grouped by cell labels, and the families their comparisons are corrected in
    (the campaign's: :data:`PAPER` for the paper's claims, :data:`OURS` for our hypotheses; ``scope``
    names what the records are, e.g. trials or cross-play pairs)."""

    records: list[dict]
    families: dict[str, Family] = dataclasses.field(default_factory=lambda: {PAPER: Family(), OURS: Family()})
    scope: str = "trials"

    def _selected(self, metric_name: str, labels: dict) -> list[tuple[dict, float]]:
        out = []
        for r in self.records:
            if all(r["trial"]["labels"].get(k) == v for k, v in labels.items()):
                v = metric(r, metric_name)
                if v is not None:
                    out.append((r, v))
        return out

    def values(self, metric_name: str, **labels) -> list[float]:
        return [v for _, v in self._selected(metric_name, labels)]

    def ci(self, metric_name: str, **labels) -> tuple[float, float, float] | None:
        """Mean and interval over the selected trials (None below :data:`MIN_SEEDS`): Student's t 95%
        interval over seeds; of :data:`FAILED_RUN` (0 or 1 per run) the exact binomial interval of the
        fraction; over cross-play pairs (records with a ``pair`` of runs) the two-way bootstrap that
        resamples each side's runs."""
        selected = self._selected(metric_name, labels)
        if len(selected) < MIN_SEEDS:
            return None
        if metric_name == FAILED_RUN:
            return binomial_ci(int(sum(v for _, v in selected)), len(selected))
        if not all("pair" in r for r, _ in selected):
            return t_interval([v for _, v in selected])
        return bootstrap_crossed_ci(self._pair_matrix(selected, labels)[0])

    def _pair_matrix(self, selected: list[tuple[dict, float]], labels: dict) -> tuple[np.ndarray, list, list]:
        rows = list(dict.fromkeys(r["pair"][0] for r, _ in selected))
        cols = list(dict.fromkeys(r["pair"][1] for r, _ in selected))
        m = np.full((len(rows), len(cols)), np.nan)
        for r, v in selected:
            m[rows.index(r["pair"][0]), cols.index(r["pair"][1])] = v
        if np.isnan(m).any() or len(selected) != m.size:
            raise ValueError(f"cross-play cell {labels}: not every pair of its {len(rows)} x {len(cols)} runs once")
        return m, rows, cols

    def units(self, metric_name: str, side: int, **labels) -> list[float]:
        """A cross-play cell as one value per run of one side (``side`` 0: the predators' runs, 1: the
        prey's): the run's mean over the other side's runs, the independent units a test compares."""
        selected = self._selected(metric_name, labels)
        if not selected:
            return []
        m, _, _ = self._pair_matrix(selected, labels)
        return [float(x) for x in (m.mean(axis=1) if side == 0 else m.mean(axis=0))]

    def compare(self, metric_name: str, a: dict, b: dict | float) -> Comparison | None:
        """The test of cell ``a`` against cell ``b`` (or a number): trials' values as they are; cross-play
        pairs per run of the side that differs (the predators' unless only the prey differ)."""
        paired = bool(self.records) and all("pair" in r for r in self.records)
        if paired:
            side = 1 if isinstance(b, dict) and a.get("predators") == b.get("predators") else 0
            a_values = self.units(metric_name, side, **a)
            b_values = self.units(metric_name, side, **b) if isinstance(b, dict) else b
        else:
            a_values = self.values(metric_name, **a)
            b_values = self.values(metric_name, **b) if isinstance(b, dict) else b
        return compare(a_values, b_values, fraction=metric_name == FAILED_RUN)

    def verdict(
        self, metric_name: str, a: dict, b: dict | float, higher_is_better: bool = True, family: str = OURS
    ) -> str:
        """The verdict on "cell ``a`` is better than ``b``", Holm-corrected in ``family``."""
        key = Family.key(self.scope, metric_name, a, b)
        op = ">" if higher_is_better else "<"
        said = f"{label_text(a)} {op} {label_text(b) if isinstance(b, dict) else f'{b:g}'} ({metric_name})"
        return self.families[family].verdict(key, self.compare(metric_name, a, b), higher_is_better, said)

    def show(self, metric_name: str, a: dict, b: dict | float, family: str = OURS) -> None:
        """Marks the comparison as printed in a table row (:meth:`Family.show`)."""
        self.families[family].show(Family.key(self.scope, metric_name, a, b))

    def corrected_p(self, metric_name: str, a: dict, b: dict | float, family: str = OURS) -> float | None:
        key = Family.key(self.scope, metric_name, a, b)
        return self.families[family].corrected(key, self.compare(metric_name, a, b))


# Labels whose values name themselves ("navigation", "DAMA", "TD3 extension"); the others print as
# key=value ("dt=0.2", "k=4", "predators=DDPG").
SELF_NAMED = ("task", "variant", "algorithm", "run", "measure", "training delay")


def label_text(labels: dict, keys: Iterable[str] | None = None, bare: tuple[str, ...] = ()) -> str:
    """A cell's labels as the tables print them ("navigation dt=0.2 k=4 DAMA"): only ``keys`` (all by
    default), and the labels in ``bare`` also without their key (where the row already names them)."""
    shown = labels if keys is None else [k for k in keys if k in labels]
    return " ".join(str(labels[k]) if k in (*SELF_NAMED, *bare) else f"{k}={labels[k]}" for k in shown)


def curve_mean(cells: Cells, key: str, step: int, **labels) -> float | None:
    """The seed mean of each run's last ``key`` at or before ``step`` env steps (None unless every run has one)."""
    runs = [r for r in cells.records if all(r["trial"]["labels"].get(k) == v for k, v in labels.items())]
    last = [[p[key] for p in r["curve"] if p.get(key) is not None and p["env_steps"] <= step] for r in runs]
    return float(np.mean([v[-1] for v in last])) if runs and all(last) else None
