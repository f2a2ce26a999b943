"""DAMA-PPO's sampling: env-steps/s of one ``sample()`` call of the tuned example's size (navigation,
dt 0.2 s, k=4, DAMA-PPO, 8 envs, 3,200 env steps, exploring, 1 torch thread) through RLlib's
MultiAgentEnvRunner and through DAMAPPOEnvRunner (each episode converted to numpy once), interleaved
call by call, and how many episode conversions each made. Writes benchmarks/results/ppo_sampling.json
and the table in docs/performance.md (between the ppo-sampling markers). Compare rows of one run.

    .venv/bin/python benchmarks/ppo_sampling.py [--repeats 8] [--note "what else ran"]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch
from perf_doc import write_section
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode

from rllib_damarl.algorithms.dama_ppo import DAMAPPOEnvRunner
from rllib_damarl.tune import experiment_file as ef

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE, EXPERIMENT = "tuned_examples/dama_ppo_navigation.yaml", "navigation-dama-ppo"


def _config():
    exp = ef.load(ROOT / EXAMPLE)[EXPERIMENT]
    exp["config"].update(centralized_critic=True, aware=True, action_delay=4, evaluation_interval=None)
    return ef.build_config(EXPERIMENT, exp)


def measure(repeats: int) -> dict:
    torch.set_num_threads(1)
    config = _config()
    steps = config.train_batch_size_per_learner
    runners = {"MultiAgentEnvRunner (RLlib)": MultiAgentEnvRunner, "DAMAPPOEnvRunner": DAMAPPOEnvRunner}
    built = {name: cls(config=config) for name, cls in runners.items()}
    conversions: list[int] = []
    to_numpy = MultiAgentEpisode.to_numpy
    MultiAgentEpisode.to_numpy = lambda self: conversions.append(1) or to_numpy(self)
    try:
        for runner in built.values():  # warm-up: the first call builds the episodes' buffers
            runner.sample(num_timesteps=steps)
        rates: dict[str, list[float]] = {name: [] for name in built}
        counts: dict[str, list[int]] = {name: [] for name in built}
        for _ in range(repeats):
            for name, runner in built.items():
                conversions.clear()
                t0 = time.perf_counter()
                runner.sample(num_timesteps=steps)
                rates[name].append(steps / (time.perf_counter() - t0))
                counts[name].append(len(conversions))
    finally:
        MultiAgentEpisode.to_numpy = to_numpy
        for runner in built.values():
            runner.stop()
    base = float(np.median(rates["MultiAgentEnvRunner (RLlib)"]))
    return {
        "env_steps_per_call": steps,
        "repeats": repeats,
        "rows": [
            {
                "runner": name,
                "env_steps_per_s": round(float(np.median(rates[name]))),
                "speedup": round(float(np.median(rates[name])) / base, 2),
                "conversions_per_call": int(np.median(counts[name])),
            }
            for name in built
        ],
    }


def write_docs(result: dict, note: str) -> None:
    lines = [
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.processor() or platform.machine()} (2 cores), "
        f"{result['env_steps_per_call']:,} env steps per `sample()` call (8 envs of navigation, dt 0.2 s, k=4, "
        f"DAMA-PPO exploring), {result['repeats']} interleaved calls each, median; "
        "`.venv/bin/python benchmarks/ppo_sampling.py`." + (f" {note}" if note else ""),
        "",
        "| env runner | env-steps/s | speed-up | episode conversions to numpy per call |",
        "|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['runner']} | {r['env_steps_per_s']:,} | {r['speedup']:.2f}x | {r['conversions_per_call']:,} |"
        )
    write_section("ppo-sampling", lines, "DAMA-PPO's sampling")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=8)
    parser.add_argument("--note", default="", help="a sentence for the docs, e.g. what else ran beside it")
    args = parser.parse_args()
    result = measure(args.repeats)
    result["note"] = args.note
    print(json.dumps(result, indent=2))
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "ppo_sampling.json").write_text(json.dumps(result, indent=2) + "\n")
    write_docs(result, args.note)


if __name__ == "__main__":
    main()
