"""Robustness curves: checkpoints evaluated greedily under test delays other than their training
delay (``damarl robustness``).

Each checkpoint plays ``episodes`` greedy episodes (from ``seed``) in its own env under each test
action delay: a number of steps (constant) or a :class:`~rllib_damarl.RandomDelay`; everything
else about the world (observation delays, initial actions, the env) stays as trained. A
delay-aware policy keeps its trained observation width: it sees the newest of the world's pending
actions when the world holds more (a longer test delay), padded at the front with the initial
action when it holds fewer (see :mod:`rllib_damarl.analysis.evaluation`). An agent trained with the
conservative actuator buffer (``RandomDelay(..., conservative=True)``, maximum ``H``) keeps its
buffer under test: every action is held until ``H`` steps after it was chosen, so a test delay
``d`` executes at ``max(d, H)`` (:func:`held`). The result per (checkpoint, test delay) is the mean
team return with a 95% bootstrap interval over the episodes.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rllib_damarl.analysis.evaluation import GreedyAgents, Trained, checkpoint_labels, load, make_world, play
from rllib_damarl.analysis.plotting import pyplot
from rllib_damarl.analysis.stats import bootstrap_ci
from rllib_damarl.delays.models import RandomDelay


def parse_delays(texts: Sequence[str]) -> list[Any]:
    """Test delays from the command line: ``3``, ``0..6`` (inclusive), ``0,2,4``, and
    ``random:0-4`` (a per-step RandomDelay(0, 4)) or ``episode:0-4`` (per episode)."""
    out: list[Any] = []
    for text in texts:
        for part in str(text).split(","):
            part = part.strip()
            m = re.fullmatch(r"(random|episode):(\d+)-(\d+)", part)
            if m:
                out.append(RandomDelay(int(m[2]), int(m[3]), per="step" if m[1] == "random" else "episode"))
                continue
            m = re.fullmatch(r"(\d+)\.\.(\d+)", part)
            if m:
                lo, hi = int(m[1]), int(m[2])
                if hi < lo:
                    raise ValueError(f"bad test delay range {part!r}: {hi} < {lo}")
                out.extend(range(lo, hi + 1))
                continue
            if re.fullmatch(r"\d+", part):
                out.append(int(part))
                continue
            raise ValueError(
                f"bad test delay {part!r}: give steps (3), a range (0..6), a list (0,2,4), "
                "random:LOW-HIGH (per step) or episode:LOW-HIGH"
            )
    if not out:
        raise ValueError("no test delays given")
    return out


def label(delay: Any) -> str:
    if isinstance(delay, RandomDelay):
        return f"{'random' if delay.per == 'step' else 'episode'}:{delay.low}-{delay.high}"
    return str(delay)


def held(delay: Any, hold: int) -> Any:
    """``delay`` (steps or a RandomDelay) as it executes behind a conservative buffer that holds
    every action until ``hold`` steps after it was chosen: ``max(d, hold)`` for every draw ``d``."""
    if not isinstance(delay, RandomDelay):
        return max(delay, hold)
    if delay.conservative:  # the test's own buffer already makes it the constant ``high``
        return max(delay.high, hold)
    if delay.high <= hold:
        return hold
    if delay.low >= hold:
        return delay
    n = delay.high - delay.low + 1
    probs = np.full(n, 1.0 / n) if delay.probs is None else np.asarray(delay.probs)
    cut = hold - delay.low  # draws low..hold all execute at hold
    return RandomDelay(
        hold, delay.high, per=delay.per, probs=[float(probs[: cut + 1].sum()), *probs[cut + 1 :]], shared=delay.shared
    )


def delays_as_met(world: Any, delay: Any) -> dict:
    """Per agent of the trained ``world``: the test ``delay`` as its agent meets it (held by the
    agent's conservative buffer, if it was trained with one)."""
    out = {}
    for aid, d in world.delays.items():
        model = d.model
        out[aid] = held(delay, model.high) if isinstance(model, RandomDelay) and model.conservative else delay
    return out


def robustness(
    checkpoints: Sequence[Any],
    delays: Sequence[Any],
    episodes: int = 100,
    seed: int = 0,
    labels: Sequence[str] | None = None,
) -> dict:
    """``{"labels", "delays", "rows"}``: rows[i][j] = {mean, low, high, std} of checkpoint i's greedy
    team return under test delay j. A checkpoint is a path or a loaded
    :class:`~rllib_damarl.analysis.evaluation.Trained`."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    labels = list(labels) if labels else checkpoint_labels(list(checkpoints))
    if len(labels) != len(checkpoints):
        raise ValueError(f"{len(labels)} labels for {len(checkpoints)} checkpoints")
    rows = []
    for ckpt in checkpoints:
        trained = ckpt if isinstance(ckpt, Trained) else load(ckpt)
        as_trained = make_world(trained)
        as_trained.close()
        row = []
        for delay in delays:
            world = make_world(trained, {"action_delay": delays_as_met(as_trained, delay)})
            try:
                returns = [e["team_return"] for e in play(world, GreedyAgents.of(trained, world), episodes, seed=seed)]
            finally:
                world.close()
            m, lo, hi = bootstrap_ci(returns)
            row.append({"mean": m, "low": lo, "high": hi, "std": float(np.std(returns))})
        rows.append(row)
    return {"labels": labels, "delays": [label(d) for d in delays], "episodes": episodes, "seed": seed, "rows": rows}


def write(result: dict, out: str | Path) -> dict[str, Path]:
    """robustness.png (return vs test delay, one line per checkpoint, 95% bands), .csv and .md."""
    plt = pyplot()

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    x = np.arange(len(result["delays"]))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name, row in zip(result["labels"], result["rows"]):
        ax.plot(x, [c["mean"] for c in row], marker="o", label=name)
        ax.fill_between(x, [c["low"] for c in row], [c["high"] for c in row], alpha=0.2)
    ax.set_xticks(x, result["delays"], rotation=30)
    ax.set_xlabel("test action delay (steps)")
    ax.set_ylabel("greedy team return")
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths = {"png": out / "robustness.png", "csv": out / "robustness.csv", "markdown": out / "robustness.md"}
    fig.savefig(paths["png"], dpi=110)
    plt.close(fig)
    with open(paths["csv"], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["checkpoint", "test_delay", "mean", "ci_low", "ci_high", "std"])
        for name, row in zip(result["labels"], result["rows"]):
            for d, c in zip(result["delays"], row):
                w.writerow([name, d, f"{c['mean']:.4f}", f"{c['low']:.4f}", f"{c['high']:.4f}", f"{c['std']:.4f}"])
    md = [
        f"Greedy team return, mean [95% CI] over {result['episodes']} episodes from seed {result['seed']}:",
        "",
        "| checkpoint | " + " | ".join(result["delays"]) + " |",
        "|---|" + "---|" * len(result["delays"]),
    ]
    for name, row in zip(result["labels"], result["rows"]):
        md.append(f"| {name} | " + " | ".join(f"{c['mean']:.2f} [{c['low']:.2f}, {c['high']:.2f}]" for c in row) + " |")
    paths["markdown"].write_text("\n".join(md) + "\n")
    return paths
