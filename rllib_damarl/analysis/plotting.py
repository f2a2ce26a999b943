"""Learning curves and delay sensitivity from Ray Tune result directories.

Every trial directory below RESULTS_DIR (one with ``params.json`` and ``result.json``) is one run.
Runs are grouped by variant (DAMA / MA / DA / DDPG, from ``centralized_critic`` and the delay
awareness; other algorithms by their name) and delay; seeds are averaged. The y value is the
greedy-evaluation team return where the run evaluated (at the iterations that evaluated, nowhere
else), else the training return (with exploration); the axis says which. Curves span only the env
steps every run of the group measured: none is drawn back to step 0.
"""

from __future__ import annotations

import json
import math
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np

from rllib_damarl.algorithms.dama_ddpg.variants import variant_name
from rllib_damarl.integration.env_config import DelayedEnvConfig
from rllib_damarl.tune import result_rows

MEASURES = {"greedy": "greedy team return per episode", "training": "training team return per episode (exploring)"}


def _readable(value) -> str:
    """A delay as a person writes it: ``2``, ``0.4 s``, ``agent_0=1, agent_1=2``, ``uniform=[0, 4]``."""
    if isinstance(value, dict):
        return ", ".join(f"{k}={_readable(v)}" for k, v in sorted(value.items(), key=lambda kv: str(kv[0])))
    return json.dumps(value) if isinstance(value, (list, tuple)) else str(value)


def _delay_label(params: dict) -> str:
    spec = DelayedEnvConfig.of(params)
    delays = {} if spec is None else spec.delays.to_dict()
    parts = []
    for kind in ("action", "observation"):
        for key, unit in ((f"{kind}_delay", ""), (f"{kind}_delay_s", " s")):
            if key in delays and delays[key] not in (0, 0.0):
                v = delays[key]
                text = (
                    f"{v}{unit}"
                    if not isinstance(v, dict)
                    else (_readable(v) if not unit else _readable({k: f"{x} s" for k, x in v.items()}))
                )
                parts.append(text if kind == "action" else f"observation {text}")
    return "; ".join(parts) or "0"


def _variant(params: dict, trial_dir: Path) -> str:
    centralized = params.get("centralized_critic")
    if centralized is None:  # not DAMA-DDPG: the trainable's name
        return trial_dir.name.split("_")[0]
    spec = DelayedEnvConfig.of(params)
    aware = True if spec is None else spec.aware
    if isinstance(aware, dict):
        return "mixed"
    return variant_name(centralized, aware)


def _read_trial(params_file: Path, result_file: Path) -> tuple[dict, list[dict]] | None:
    """A trial's params and result rows; None, with a warning naming the file, where one is torn or
    not what Tune writes (a run killed while writing it, a disk that filled up, a stray file)."""
    try:
        params = json.loads(params_file.read_bytes().decode("utf-8"))
        if not isinstance(params, dict):
            raise ValueError(f"a JSON {type(params).__name__}, not the trial's config")
    except (OSError, ValueError) as e:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        warnings.warn(f"{params_file}: unreadable ({type(e).__name__}: {e}); its run is left out", stacklevel=2)
        return None
    try:
        rows = result_rows.read(result_file)
    except (OSError, ValueError) as e:
        warnings.warn(f"{result_file}: unreadable ({type(e).__name__}: {e}); its run is left out", stacklevel=2)
        return None
    if not rows and result_file.stat().st_size:
        warnings.warn(f"{result_file}: no result rows in it (torn or not Tune's); its run is left out", stacklevel=2)
    return params, rows


def read_runs(results_dir: str | Path) -> list[dict]:
    """Every trial below ``results_dir``: its variant, delay, seed, measure and (steps, return) curve.
    A trial whose files cannot be read is left out with a warning naming the file."""
    runs = []
    for params_file in sorted(Path(results_dir).glob("**/params.json")):
        trial = params_file.parent
        result_file = trial / "result.json"
        if not result_file.is_file():
            continue
        read = _read_trial(params_file, result_file)
        if read is None:
            continue
        params, rows = read
        points, measure = result_rows.greedy_points(rows, params.get("evaluation_interval")), "greedy"
        if not points:
            points, measure = result_rows.training_points(rows), "training"
        if points:
            runs.append(
                {
                    "trial": str(trial),
                    "variant": _variant(params, trial),
                    "delay": _delay_label(params),
                    "seed": params.get("seed"),
                    "measure": measure,
                    "steps": [p[0] for p in points],
                    "returns": [p[1] for p in points],
                }
            )
    return runs


def _delay_order(label: str) -> tuple:
    """Constant delays by value first, then the others (per-agent, random) by name."""
    try:
        return 0, float(label.split()[0]), ""
    except ValueError:
        return 1, 0.0, label


def summarize(runs: list[dict]) -> list[dict]:
    """Per (variant, delay, measure): final return mean, std and count over runs."""
    groups = defaultdict(list)
    for r in runs:
        groups[(r["variant"], r["delay"], r["measure"])].append(r["returns"][-1])
    rows = []
    for (variant, delay, measure), finals in sorted(
        groups.items(), key=lambda g: (g[0][0], _delay_order(g[0][1]), g[0][2])
    ):
        v = np.array(finals)
        rows.append(
            {
                "variant": variant,
                "delay": delay,
                "measure": measure,
                "runs": len(v),
                "final_return_mean": float(v.mean()),
                "final_return_std": float(v.std()),
            }
        )
    return rows


def _y_label(measures: set[str]) -> str:
    return (
        MEASURES[next(iter(measures))]
        if len(measures) == 1
        else "team return per episode (greedy or training: see legend)"
    )


def pyplot():
    """matplotlib's ``pyplot`` on the Agg backend (files, no display), imported on first use: the
    one place that picks the backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot(results_dir: str | Path, out_dir: str | Path | None = None) -> dict:
    """Writes learning_curves.png, delay_sensitivity.png, summary.csv and summary.md; returns their paths."""
    plt = pyplot()

    runs = read_runs(results_dir)
    if not runs:
        raise FileNotFoundError(f"no Tune trial results (params.json + result.json) under {results_dir}")
    out = Path(out_dir or results_dir)
    out.mkdir(parents=True, exist_ok=True)
    measures = {r["measure"] for r in runs}

    groups = defaultdict(list)
    for r in runs:
        groups[(r["variant"], r["delay"], r["measure"])].append(r)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (variant, delay, measure), members in sorted(groups.items(), key=lambda g: (g[0][0], _delay_order(g[0][1]))):
        lo, hi = max(m["steps"][0] for m in members), min(m["steps"][-1] for m in members)
        grid = np.linspace(lo, hi, 50) if hi > lo else np.array([hi])  # only where every run measured
        ys = np.array([np.interp(grid, m["steps"], m["returns"]) for m in members])
        mean = ys.mean(0)
        half = 1.96 * ys.std(0, ddof=1) / math.sqrt(len(ys)) if len(ys) > 1 else np.zeros_like(mean)
        label = f"{variant}, delay {delay} (n={len(ys)})" + (f", {measure}" if len(measures) > 1 else "")
        ax.plot(grid, mean, marker="o" if len(grid) == 1 else None, label=label)
        ax.fill_between(grid, mean - half, mean + half, alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel(_y_label(measures))
    ax.set_title("learning curves (mean, 95% CI over seeds)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    curves = out / "learning_curves.png"
    fig.savefig(curves, dpi=100)
    plt.close(fig)

    rows = summarize(runs)
    labels = sorted({r["delay"] for r in rows}, key=_delay_order)
    numeric = all(_delay_order(label)[0] == 0 for label in labels)
    position = {label: (_delay_order(label)[1] if numeric else i) for i, label in enumerate(labels)}
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(labels)), 4))
    by_variant = defaultdict(list)
    for row in rows:
        by_variant[(row["variant"], row["measure"])].append(row)
    for (variant, measure), vrows in sorted(by_variant.items()):
        ax.errorbar(
            [position[r["delay"]] for r in vrows],
            [r["final_return_mean"] for r in vrows],
            yerr=[r["final_return_std"] for r in vrows],
            marker="o",
            capsize=3,
            label=variant + (f", {measure}" if len(measures) > 1 else ""),
        )
    if not numeric:  # per-agent or random delays: one labelled point each
        ax.set_xticks(range(len(labels)), labels, rotation=20, ha="right", fontsize=8)
    ax.set_xlabel("action delay (steps, or as labelled)")
    ax.set_ylabel("final " + _y_label(measures))
    ax.set_title("delay sensitivity (mean ± std over seeds)")
    ax.legend()
    fig.tight_layout()
    sensitivity = out / "delay_sensitivity.png"
    fig.savefig(sensitivity, dpi=100)
    plt.close(fig)

    csv = out / "summary.csv"
    csv.write_text(
        "variant,delay,measure,runs,final_return_mean,final_return_std\n"
        + "".join(
            f'{r["variant"]},"{r["delay"]}",{r["measure"]},{r["runs"]},{r["final_return_mean"]:.3f},{r["final_return_std"]:.3f}\n'
            for r in rows
        )
    )
    md = out / "summary.md"
    md.write_text(
        "| variant | delay | return | runs | final return (mean ± std) |\n|---|---|---|---|---|\n"
        + "".join(
            f"| {r['variant']} | {r['delay']} | {r['measure']} | {r['runs']} | "
            f"{r['final_return_mean']:.2f} ± {r['final_return_std']:.2f} |\n"
            for r in rows
        )
    )
    return {
        "learning_curves": str(curves),
        "delay_sensitivity": str(sensitivity),
        "csv": str(csv),
        "markdown": str(md),
        "rows": rows,
    }
