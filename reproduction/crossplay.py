"""Table II's cross-play: the predators of every ``table2`` trial against the prey of every
``table2`` trial at the same delay (20 x 20 runs per delay: 4 variants x 5 seeds each side).

Each pair plays :data:`CROSSPLAY_EPISODES` greedy episodes from the fixed seed
:data:`~reproduction.trials.FINAL_EVAL_SEED`, in the predators' world (env and delays),
from the trials' committed modules (``keep_modules``), so it runs on any machine. One file per
delay, ``docs/data/reproduction/table2/crossplay-<delay>s.json``, written once all trials of that
delay have finished, and written again when the delay's trials change (seeds added); the report reads
a cell (predators' variant, prey's variant) as the mean over its seed pairs.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from reproduction.records import is_finished, play_finished, results_dir
from reproduction.trials import FINAL_EVAL_SEED, Trial, trials
from rllib_damarl.analysis.evaluation import Trained, crossplay_runs

CROSSPLAY_EPISODES = 50


def crossplay_path(delay_s: float, root: Path) -> Path:
    return results_dir("table2", root) / f"crossplay-{delay_s}s.json"


def run_crossplay(
    root: Path, log: Callable[[str], None] = print, episodes: int | None = None, defined: list[Trial] | None = None
) -> list[Path]:
    """Writes the cross-play file of every delay whose trials have all finished, unless its file
    already holds exactly those runs."""
    episodes = episodes or CROSSPLAY_EPISODES
    defined = defined if defined is not None else trials("table2")

    def play(group: list[Trial], runs: list[Trained]) -> dict:
        return {
            "delay_s": group[0].labels["delay_s"],
            "episodes": episodes,
            "seed": FINAL_EVAL_SEED,
            "runs": [{"trial": t.name, "variant": t.labels["variant"], "seed": t.seed} for t in group],
            # [predators' run][prey's run] -> {mean, std, metric}
            "matrix": crossplay_runs(runs, episodes=episodes, seed=FINAL_EVAL_SEED)["matrix"],
        }

    written = []
    for delay_s in sorted({t.labels["delay_s"] for t in defined}):
        group = [t for t in defined if t.labels["delay_s"] == delay_s]
        out = crossplay_path(delay_s, root)
        if _played(out) == [t.name for t in group] or not all(is_finished(t, root) for t in group):
            continue
        log(f"cross-play at {delay_s} s: {len(group)} x {len(group)} runs, {episodes} episodes each")
        written.append(play_finished(out, group, play, root, log))
    return written


def _played(path: Path) -> list[str] | None:
    """The trials a cross-play file played, in its order (None: no readable file)."""
    try:
        return [run["trial"] for run in json.loads(path.read_text())["runs"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def pair_records(root: Path) -> list[dict]:
    """Every (predators' run, prey's run) pair of the cross-play files as report records: labels
    delay_s / predators / prey, metric ``touches_per_episode``, and ``pair`` (the two runs' trial
    names: the report's intervals resample the runs, not the pairs)."""
    out = []
    for path in sorted(results_dir("table2", root).glob("crossplay-*s.json")):
        data = json.loads(path.read_text())
        runs = data["runs"]
        for i, row in enumerate(data["matrix"]):
            for j, cell in enumerate(row):
                out.append(
                    {
                        "trial": {
                            "labels": {
                                "delay_s": data["delay_s"],
                                "predators": runs[i]["variant"],
                                "prey": runs[j]["variant"],
                            }
                        },
                        "pair": (runs[i]["trial"], runs[j]["trial"]),
                        "final_eval": {"touches_per_episode": {"mean": cell["mean"]}},
                    }
                )
    return out
