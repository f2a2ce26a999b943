"""Plots the intersection learning runs (reproduction/experiments/intersection_learning.py JSONs): the greedy
success and crash rates on the validation episodes along training, one line per seed, and prints the
markdown table of the test episodes (final and selected checkpoint).

    .venv/bin/python reproduction/experiments/plot_intersection_learning.py docs/data/intersection_learning \
        docs/img/intersection_learning.png
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from rllib_damarl.analysis.plotting import pyplot

plt = pyplot()


def load(src: str) -> dict[tuple[float, str], list[dict]]:
    runs = defaultdict(list)
    for f in sorted(Path(src).glob("*.json")):
        r = json.loads(f.read_text())
        runs[(r["delay_s"], r["variant"])].append(r)
    return runs


def pct(values: list[float]) -> str:
    return " / ".join(f"{100 * v:.0f}" for v in values)


def table(runs: dict) -> str:
    rows = [
        "| delay | variant | checkpoint | success % (per seed) | mean success | crash % (per seed) | mean crash "
        "| stuck mean |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (delay, variant), rs in sorted(runs.items(), key=lambda kv: (kv[0][0], kv[0][1] != "DAMA")):
        rs = sorted(rs, key=lambda r: r["seed"])
        for which in ("final", "selected"):
            s, c, k = ([r[which][m] for r in rs] for m in ("success", "crash", "stuck"))
            rows.append(
                f"| {delay:g} s | {variant} | {which} | {pct(s)} | **{100 * np.mean(s):.0f}%** | {pct(c)} | "
                f"{100 * np.mean(c):.0f}% | {100 * np.mean(k):.0f}% |"
            )
    return "\n".join(rows)


def main(src: str, dst: str) -> None:
    runs = load(src)
    delays = sorted({d for d, _ in runs})
    fig, axes = plt.subplots(2, len(delays), figsize=(5 * len(delays), 6), sharex=True, sharey=True, squeeze=False)
    colors = {"DAMA": "tab:blue", "MA": "tab:orange"}
    for j, delay in enumerate(delays):
        for variant in ("DAMA", "MA"):
            for n, r in enumerate(sorted(runs.get((delay, variant), []), key=lambda r: r["seed"])):
                x = [c["env_steps"] for c in r["curve"]]
                for i, metric in enumerate(("success", "crash")):
                    axes[i][j].plot(
                        x,
                        [100 * c[metric] for c in r["curve"]],
                        color=colors[variant],
                        alpha=0.8,
                        marker=".",
                        label=variant if n == 0 else None,
                    )
        axes[0][j].set_title(f"action delay {delay:g} s")
        axes[1][j].set_xlabel("env steps")
    axes[0][0].set_ylabel("greedy success %")
    axes[1][0].set_ylabel("greedy crash %")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("damarl/intersection: validation episodes along training (one line per seed)")
    fig.tight_layout()
    fig.savefig(dst, dpi=90)
    print(table(runs))


if __name__ == "__main__":
    main(*sys.argv[1:3])
