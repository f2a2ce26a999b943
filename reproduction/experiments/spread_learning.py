"""Learning curves of DAMA-DDPG variants on cooperative navigation (damarl/mpe_spread, N=3,
25-step episodes, continuous actions, paper preset), with greedy evaluation.

    .venv/bin/python reproduction/experiments/spread_learning.py --variant DAMA --delay 1 --seed 0 --steps 625000

Writes results/spread_learning/<variant>_k<delay>_s<seed>.json: the greedy-evaluation team return
(sum over agents per episode, mean of --eval-episodes episodes) every --eval-every env steps.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import ray
import torch

from rllib_damarl import with_delays
from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig
from rllib_damarl.algorithms.dama_ddpg.variants import VARIANTS
from rllib_damarl.integration.local_ray import start_local_ray


def build(variant: str, delay: int, seed: int, steps: int, eval_episodes: int):
    centralized, aware = VARIANTS[variant]
    agents = ["agent_0", "agent_1", "agent_2"]
    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": 3, "max_cycles": 25})
        .multi_agent(policies=agents, policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=8, rollout_fragment_length=25)
        .training(centralized_critic=centralized, exploration_anneal_timesteps=steps)
        .evaluation(
            evaluation_interval=None,
            evaluation_duration=eval_episodes,
            evaluation_duration_unit="episodes",
            evaluation_num_env_runners=0,
            evaluation_config={"explore": False, "num_envs_per_env_runner": 1},
        )
        .reporting(min_sample_timesteps_per_iteration=5000)
        .debugging(seed=seed)
    )
    return with_delays(config, action_delay=delay, aware=aware)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", choices=sorted(VARIANTS), default="DAMA")
    p.add_argument("--delay", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=625_000)
    p.add_argument("--eval-every", type=int, default=62_500)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--out", default="results/spread_learning")
    args = p.parse_args()

    torch.set_num_threads(1)
    start_local_ray(1, log_to_driver=False)
    algo = build(args.variant, args.delay, args.seed, args.steps, args.eval_episodes).build_algo()
    curve, t0, next_eval, steps = [], time.time(), args.eval_every, 0
    while steps < args.steps:
        result = algo.train()
        steps = int(result["env_runners"]["num_env_steps_sampled_lifetime"])
        if steps >= next_eval or steps >= args.steps:
            ev = algo.evaluate()["env_runners"]
            curve.append(
                {
                    "env_steps": steps,
                    "eval_return": ev["episode_return_mean"],
                    "train_return": result["env_runners"].get("episode_return_mean"),
                    "wall_s": round(time.time() - t0, 1),
                }
            )
            print(json.dumps(curve[-1]), flush=True)
            next_eval += args.eval_every
    algo.stop()
    ray.shutdown()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "variant": args.variant,
        "delay": args.delay,
        "seed": args.seed,
        "steps": steps,
        "final_eval_return": curve[-1]["eval_return"],
        "wall_s": round(time.time() - t0, 1),
        "curve": curve,
    }
    (out / f"{args.variant}_k{args.delay}_s{args.seed}.json").write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
