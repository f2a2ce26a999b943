"""Plots the spread learning runs (reproduction/experiments/spread_learning.py JSONs): mean and min-max over seeds.

.venv/bin/python reproduction/experiments/plot_spread_learning.py docs/data/spread_learning \
    docs/img/spread_k1_dama_vs_ma.png
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from rllib_damarl.analysis.plotting import pyplot

plt = pyplot()


def main(src: str, dst: str) -> None:
    runs = defaultdict(list)
    for f in sorted(Path(src).glob("*.json")):
        r = json.loads(f.read_text())
        runs[f"{r['variant']} (k={r['delay']})"].append(r)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, rs in sorted(runs.items()):
        x = np.array([c["env_steps"] for c in rs[0]["curve"]])
        y = np.array([[c["eval_return"] for c in r["curve"]] for r in rs])
        ax.plot(x, y.mean(0), marker="o", label=f"{label}, {len(rs)} seeds")
        ax.fill_between(x, y.min(0), y.max(0), alpha=0.2)
    ax.axhline(-79, color="grey", ls=":", label="random policy")
    ax.axhline(-48, color="red", ls="--", lw=0.8, label="target for DAMA (-48)")
    ax.set_xlabel("env steps")
    ax.set_ylabel("greedy team return (100 episodes)")
    ax.set_title("Cooperative navigation, 1-step delay, paper preset")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(dst, dpi=100)


if __name__ == "__main__":
    main(*sys.argv[1:3])
