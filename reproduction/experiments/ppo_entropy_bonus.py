"""Why DAMA-PPO's tuned example has no entropy bonus and a state-independent log std: its policies'
mean entropy and exploring return per iteration on its own settings (navigation, dt 0.2 s, k=4,
DAMA-PPO, seed 0), one run per setting: ``entropy_coeff`` 0.01 (MAPPO's, whose MPE actions are
discrete) with RLlib's default log std (a network output), 0 with it, and 0 with ``free_log_std``
(one learned log std per action dimension: the tuned example). The actions are a Gaussian clipped
to the Box: past the bounds a wider Gaussian costs no return. Writes
docs/data/dama_ppo_entropy_bonus.json.

    .venv/bin/python -m reproduction.experiments.ppo_entropy_bonus [--iterations 60]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import ray
import torch

from reproduction.training import policy_entropy
from rllib_damarl.integration.local_ray import start_local_ray
from rllib_damarl.tune import experiment_file as ef

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE, EXPERIMENT = "tuned_examples/dama_ppo_navigation.yaml", "navigation-dama-ppo"
SETTINGS = {  # name -> (entropy_coeff, free_log_std)
    "entropy 0.01, network log std": (0.01, False),
    "entropy 0, network log std": (0.0, False),
    "entropy 0, free log std (the tuned example)": (0.0, True),
}


def run(entropy_coeff: float, free_log_std: bool, iterations: int) -> list[dict]:
    exp = ef.load(ROOT / EXAMPLE)[EXPERIMENT]
    exp["config"].update(
        centralized_critic=True, aware=True, action_delay=4, evaluation_interval=None, entropy_coeff=entropy_coeff
    )
    exp["config"]["_model_config"] = {**exp["config"]["_model_config"], "free_log_std": free_log_std}
    algo = ef.build_config(EXPERIMENT, exp).build_algo()
    rows = []
    try:
        for _ in range(iterations):
            result = algo.train()
            train_return = result["env_runners"].get("episode_return_mean")
            explored = None if train_return is None or math.isnan(train_return) else round(train_return, 2)
            rows.append(
                {
                    "iteration": int(result["training_iteration"]),
                    "env_steps": int(result["env_runners"]["num_env_steps_sampled_lifetime"]),
                    "entropy": policy_entropy(result),
                    "train_return": explored,
                }
            )
            print(entropy_coeff, free_log_std, rows[-1], flush=True)
    finally:
        algo.stop()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=60)
    args = parser.parse_args()
    torch.set_num_threads(1)
    start_local_ray(1, log_to_driver=False)
    try:
        runs = {name: run(*setting, args.iterations) for name, setting in SETTINGS.items()}
    finally:
        ray.shutdown()
    out = ROOT / "docs" / "data" / "dama_ppo_entropy_bonus.json"
    record = {"example": EXAMPLE, "experiment": EXPERIMENT, "k": 4, "seed": 0, "runs": runs}
    out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"written: {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
