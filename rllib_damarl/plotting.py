"""Learning curves and delay sensitivity from Ray Tune result directories.

Every trial directory below RESULTS_DIR (one with ``params.json`` and ``result.json``) is one run.
Runs are grouped by variant (DAMA / MA / DA / DDPG, from ``centralized_critic`` and the delay
awareness; other algorithms by their name) and action delay; seeds are averaged. The y value is the
greedy-evaluation team return when the run evaluated (its evaluation points only), else the
training return.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from rllib_damarl.delayed_env_config import DelayedEnvConfig

EVAL_KEY = ("evaluation", "env_runners", "episode_return_mean")
TRAIN_KEY = ("env_runners", "episode_return_mean")
STEPS_KEY = ("env_runners", "num_env_steps_sampled_lifetime")


def _get(d: dict, path: tuple):
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return None
        d = d[p]
    return d


def _delay_label(params: dict) -> str:
    spec = DelayedEnvConfig.of(params)
    delays = {} if spec is None else spec.delays.to_dict()
    for key, unit in (("action_delay", ""), ("action_delay_s", " s")):
        if key in delays:
            v = delays[key]
            return f"{v}{unit}" if not isinstance(v, dict) else json.dumps(v, sort_keys=True)
    return "0"


def _variant(params: dict, trial_dir: Path) -> str:
    centralized = params.get("centralized_critic")
    if centralized is None:  # not DAMA-DDPG: the trainable's name
        return trial_dir.name.split("_")[0]
    spec = DelayedEnvConfig.of(params)
    aware = True if spec is None else spec.aware
    if isinstance(aware, dict):
        return "mixed"
    return {(True, True): "DAMA", (True, False): "MA", (False, True): "DA", (False, False): "DDPG"}[(bool(centralized), bool(aware))]


def read_runs(results_dir: str | Path) -> list[dict]:
    """Every trial below ``results_dir``: its variant, delay, seed and (steps, return) curve."""
    runs = []
    for params_file in sorted(Path(results_dir).glob("**/params.json")):
        trial = params_file.parent
        result_file = trial / "result.json"
        if not result_file.is_file():
            continue
        params = json.loads(params_file.read_text())
        rows = [json.loads(line) for line in result_file.read_text().splitlines() if line.strip()]
        key = EVAL_KEY if any(_get(r, EVAL_KEY) is not None for r in rows) else TRAIN_KEY
        steps, values = [], []
        for r in rows:
            v, s = _get(r, key), _get(r, STEPS_KEY) or r.get("num_env_steps_sampled_lifetime")
            if v is not None and s is not None and math.isfinite(v):
                steps.append(float(s))
                values.append(float(v))
        if steps:
            runs.append({"trial": str(trial), "variant": _variant(params, trial), "delay": _delay_label(params),
                         "seed": params.get("seed"), "steps": steps, "returns": values})
    return runs


def summarize(runs: list[dict]) -> list[dict]:
    """Per (variant, delay): final return mean, std and count over runs."""
    groups = defaultdict(list)
    for r in runs:
        groups[(r["variant"], r["delay"])].append(r["returns"][-1])
    def order(item):
        (variant, delay), _ = item
        try:
            return variant, 0, float(str(delay).split()[0]), ""
        except ValueError:
            return variant, 1, 0.0, str(delay)

    rows = []
    for (variant, delay), finals in sorted(groups.items(), key=order):
        v = np.array(finals)
        rows.append({"variant": variant, "delay": delay, "runs": len(v), "final_return_mean": float(v.mean()),
                     "final_return_std": float(v.std())})
    return rows


def plot(results_dir: str | Path, out_dir: str | Path | None = None) -> dict:
    """Writes learning_curves.png, delay_sensitivity.png, summary.csv and summary.md; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = read_runs(results_dir)
    if not runs:
        raise FileNotFoundError(f"no Tune trial results (params.json + result.json) under {results_dir}")
    out = Path(out_dir or results_dir)
    out.mkdir(parents=True, exist_ok=True)

    groups = defaultdict(list)
    for r in runs:
        groups[(r["variant"], r["delay"])].append(r)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (variant, delay), members in sorted(groups.items()):
        grid = np.linspace(0, min(m["steps"][-1] for m in members), 50)
        ys = np.array([np.interp(grid, m["steps"], m["returns"]) for m in members])
        mean = ys.mean(0)
        half = 1.96 * ys.std(0, ddof=1) / math.sqrt(len(ys)) if len(ys) > 1 else np.zeros_like(mean)
        ax.plot(grid, mean, label=f"{variant}, delay {delay} (n={len(ys)})")
        ax.fill_between(grid, mean - half, mean + half, alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("team return per episode")
    ax.set_title("learning curves (mean, 95% CI over seeds)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    curves = out / "learning_curves.png"
    fig.savefig(curves, dpi=100)
    plt.close(fig)

    rows = summarize(runs)
    fig, ax = plt.subplots(figsize=(6, 4))
    by_variant = defaultdict(list)
    for row in rows:
        by_variant[row["variant"]].append(row)
    for variant, vrows in sorted(by_variant.items()):
        def key(row):
            try:
                return float(str(row["delay"]).split()[0])
            except ValueError:
                return math.inf
        vrows = sorted(vrows, key=key)
        x = [key(r) for r in vrows]
        ax.errorbar(x, [r["final_return_mean"] for r in vrows], yerr=[r["final_return_std"] for r in vrows],
                    marker="o", capsize=3, label=variant)
    ax.set_xlabel("action delay")
    ax.set_ylabel("final team return")
    ax.set_title("delay sensitivity")
    ax.legend()
    fig.tight_layout()
    sensitivity = out / "delay_sensitivity.png"
    fig.savefig(sensitivity, dpi=100)
    plt.close(fig)

    csv = out / "summary.csv"
    csv.write_text("variant,delay,runs,final_return_mean,final_return_std\n" + "".join(
        f"{r['variant']},{r['delay']},{r['runs']},{r['final_return_mean']:.3f},{r['final_return_std']:.3f}\n" for r in rows))
    md = out / "summary.md"
    md.write_text("| variant | delay | runs | final return (mean ± std) |\n|---|---|---|---|\n" + "".join(
        f"| {r['variant']} | {r['delay']} | {r['runs']} | {r['final_return_mean']:.2f} ± {r['final_return_std']:.2f} |\n"
        for r in rows))
    return {"learning_curves": str(curves), "delay_sensitivity": str(sensitivity), "csv": str(csv), "markdown": str(md),
            "rows": rows}
