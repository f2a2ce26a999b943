"""Does sampling while updating learn as well? Fig. 4's navigation cell (DAMA, k = 1) with
``sample_during_update`` against the campaign's own runs of that cell.

Each seed runs the campaign's trial of that cell (``tuned_examples/fig4_cooperative_tasks.yaml``,
cooperative navigation, 625k env steps, the paper preset, the campaign's final greedy evaluation of
100 episodes from seed 10,000) with two overrides: ``sample_during_update: true`` and
``num_env_runners: 1`` (sampling in a remote env runner on the second core). The check: the seeds'
mean greedy team return lies inside the Student's t 95% interval of the campaign's cell (its 5
serial runs, ``docs/data/reproduction/fig4/navigation-DAMA-s*.json``). One result file per seed
under ``benchmarks/results/parallel_learning/`` (a finished seed is not run again: the script
resumes), and the verdict in ``benchmarks/results/parallel_learning.json``.

    .venv/bin/python benchmarks/parallel_learning.py [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OUT = ROOT / "benchmarks" / "results" / "parallel_learning"
OVERRIDES = {"sample_during_update": True, "num_env_runners": 1}


def trial(seed: int):
    from reproduction.trials import Trial, trials

    (base,) = [t for t in trials("fig4") if t.name == f"navigation-DAMA-s{seed}"]
    return Trial(
        campaign="parallel-learning",
        name=f"navigation-DAMA-s{seed}-sample-during-update",
        file=base.file,
        experiment=base.experiment,
        labels={**base.labels, "sampling": "sample_during_update"},
        overrides={**base.overrides, **OVERRIDES},
    )


def run(seed: int) -> dict:
    from reproduction.records import experiment_of
    from reproduction.training import run_trial

    t = trial(seed)
    path = OUT / f"{t.name}.json"
    if path.is_file():
        return json.loads(path.read_text())
    record = run_trial(t, experiment_of(t, ROOT), ROOT / "results" / "parallel_learning" / t.name, resume_every_s=None)
    record.pop("checkpoint", None)  # a path of this machine, not committed
    OUT.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1) + "\n")
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    from rllib_damarl.analysis.stats import t_interval

    records = {seed: run(seed) for seed in args.seeds}
    ours = [r["final_eval"]["team_return"]["mean"] for r in records.values()]
    campaign = [
        json.loads(p.read_text())["final_eval"]["team_return"]["mean"]
        for p in sorted((ROOT / "docs" / "data" / "reproduction" / "fig4").glob("navigation-DAMA-s*.json"))
    ]
    mean, low, high = t_interval(campaign)
    verdict = {
        "cell": "Fig. 4 navigation, DAMA, k = 1 (docs/data/reproduction/fig4/navigation-DAMA-s*.json)",
        "campaign_serial": {"n": len(campaign), "mean": round(mean, 3), "t95": [round(low, 3), round(high, 3)]},
        "sample_during_update": {
            "seeds": args.seeds,
            "team_returns": [round(v, 3) for v in ours],
            "mean": round(sum(ours) / len(ours), 3),
            "wall_s": [round(r["wall_s"]) for r in records.values()],
        },
    }
    verdict["inside_the_campaign_interval"] = bool(low <= verdict["sample_during_update"]["mean"] <= high)
    (ROOT / "benchmarks" / "results" / "parallel_learning.json").write_text(json.dumps(verdict, indent=2) + "\n")
    print(json.dumps(verdict, indent=2))


if __name__ == "__main__":
    main()
