"""(c) A Ray Tune delay sweep in Python: DAMA vs MA on cooperative navigation for k in {0, 1, 2}.

Delays and delay awareness live in env_config, so `tune.grid_search` works on both. Afterwards
`damarl plot <storage>/delay_sweep` draws the curves and return-vs-delay per variant.

    .venv/bin/python examples/tune_delay_sweep.py [--env-steps 100000] [--storage results]
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=100_000)
    parser.add_argument("--delays", default="0,1,2")
    parser.add_argument("--storage", default="results")
    args = parser.parse_args(argv)

    import ray
    from ray import tune

    import rllib_damarl  # noqa: F401  (registers "DAMADDPG" and the env names)
    from rllib_damarl import DAMADDPGConfig, with_delays

    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies={"agent_0", "agent_1", "agent_2"}, policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=4)
        .training(exploration_anneal_timesteps=args.env_steps)
        .reporting(min_sample_timesteps_per_iteration=min(5000, args.env_steps))
    )
    config = with_delays(
        config,
        action_delay=tune.grid_search([int(k) for k in args.delays.split(",")]),
        aware=tune.grid_search([True, False]),
    )
    ray.init(num_cpus=2, include_dashboard=False, configure_logging=False, ignore_reinit_error=True)
    results = tune.Tuner(
        "DAMADDPG",
        param_space=config,
        run_config=tune.RunConfig(
            name="delay_sweep",
            storage_path=str(Path(args.storage).resolve()),
            stop={"num_env_steps_sampled_lifetime": args.env_steps},
            verbose=1,
        ),
    ).fit()
    for r in results:
        d = r.config["env_config"]
        print(
            f"k={d['delays']['action_delay']} aware={d['aware']}: "
            f"return {r.metrics['env_runners']['episode_return_mean']:.2f}"
        )
    return results


if __name__ == "__main__":
    main()
