"""The ``delay-models`` campaign's test: every finished run under the test delays
(:data:`~reproduction.trials.TEST_DELAYS`), as ``damarl robustness`` does it.

Each run plays :data:`~reproduction.trials.FINAL_EVAL_EPISODES` greedy episodes from the
fixed seed :data:`~reproduction.trials.FINAL_EVAL_SEED` under each test delay, from its
committed modules (``keep_modules``), so it runs on any machine. One file per run,
``docs/data/reproduction/delay-models/tests/<trial>.json``, written once the run has finished; the
report reads a cell (training delay, test delay) as the mean over the seeds of the runs' means.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from reproduction.records import is_finished, play_finished, results_dir
from reproduction.trials import FINAL_EVAL_EPISODES, FINAL_EVAL_SEED, TEST_DELAYS, Trial, trials
from rllib_damarl.analysis.evaluation import Trained
from rllib_damarl.analysis.robustness import parse_delays, robustness


def delay_tests_path(trial: Trial, root: Path) -> Path:
    return results_dir(trial.campaign, root) / "tests" / f"{trial.name}.json"


def run_delay_tests(
    root: Path, log: Callable[[str], None] = print, episodes: int | None = None, defined: list[Trial] | None = None
) -> list[Path]:
    """Writes the test file of every finished run that has none."""
    episodes = episodes or FINAL_EVAL_EPISODES
    delays = parse_delays(TEST_DELAYS)

    def play(tested: list[Trial], runs: list[Trained]) -> dict:
        (trial,) = tested
        result = robustness(runs, delays, episodes=episodes, seed=FINAL_EVAL_SEED, labels=[trial.name])
        return {
            "trial": trial.name,
            "labels": trial.labels,
            "seed": trial.seed,
            "episodes": episodes,
            "test_seed": FINAL_EVAL_SEED,
            "test_delays": result["delays"],
            "returns": result["rows"][0],
        }

    written = []
    for trial in defined if defined is not None else trials("delay-models"):
        out = delay_tests_path(trial, root)
        if out.exists() or not is_finished(trial, root):
            continue
        log(f"testing {trial.name} under {len(delays)} test delays, {episodes} episodes each")
        written.append(play_finished(out, [trial], play, root, log))
    return written


def delay_test_records(root: Path) -> list[dict]:
    """Every (run, test delay) of the test files as report records: the run's labels plus
    ``test delay``, metric ``team_return``."""
    out = []
    for path in sorted((results_dir("delay-models", root) / "tests").glob("*.json")):
        data = json.loads(path.read_text())
        for delay, cell in zip(data["test_delays"], data["returns"]):
            out.append(
                {
                    "trial": {"labels": {**data["labels"], "test delay": delay}},
                    "final_eval": {"team_return": {"mean": cell["mean"]}},
                }
            )
    return out
