"""(b) Only the delayed env + PendingActions, with a built-in RLlib algorithm (PPO).

The two pieces wired by hand (what `with_delays` does for you): the env creator wraps the task in a
DelayedMultiAgentEnv, and the env-to-module connector appends each agent's pending actions.

    .venv/bin/python examples/ppo_with_delays.py [--iterations 5]
"""

from __future__ import annotations

import argparse


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    args = parser.parse_args(argv)

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    from rllib_damarl import DelayedMultiAgentEnv, MPEEnv, PendingActions

    delays = {"action_delay": {"agent_0": 2, "agent_1": 1, "agent_2": 0}}
    register_env("my_delayed_spread", lambda cfg: DelayedMultiAgentEnv(MPEEnv("spread"), **delays))
    config = (
        PPOConfig()
        .environment("my_delayed_spread")
        .multi_agent(policies={"agent_0", "agent_1", "agent_2"}, policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, env_to_module_connector=lambda env, spaces, device: PendingActions(**delays))
        .training(train_batch_size_per_learner=1000, minibatch_size=250, num_epochs=2)
    )
    ray.init(num_cpus=2, include_dashboard=False, configure_logging=False, ignore_reinit_error=True)
    algo = config.build_algo()
    print("observation sizes:", {m: algo.get_module(m).observation_space.shape[0] for m in sorted(config.policies)})
    for i in range(args.iterations):
        result = algo.train()
        print(f"iter {i + 1}: team return {result['env_runners']['episode_return_mean']:.2f}")
    algo.stop()
    return result


if __name__ == "__main__":
    main()
