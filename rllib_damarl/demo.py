"""The main job (``make demo``): delay-aware PPO on cooperative navigation with a delayed world.

Every agent acts through a ``--action-delay``-step delay; with ``--aware`` (default) each agent
sees its pending actions. Runs on a local embedded Ray (2 CPUs) unless ``--address`` is given,
prints one line per iteration and a summary at the end.

    python -m rllib_damarl.demo [--iterations 10] [--action-delay 1] [--no-aware]
"""

from __future__ import annotations

import argparse
import time


def build_config(action_delay: int, aware: bool, num_env_runners: int, seed: int):
    from ray.rllib.algorithms.ppo import PPOConfig

    from rllib_damarl import with_delays

    agents = ["agent_0", "agent_1", "agent_2"]
    config = (
        PPOConfig()
        .environment("damarl/mpe_spread", env_config={"N": 3, "max_cycles": 25})
        .multi_agent(policies=set(agents), policy_mapping_fn=lambda aid, *args, **kwargs: aid)
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=4, rollout_fragment_length=100)
        .training(train_batch_size_per_learner=2000, minibatch_size=500, num_epochs=5, lr=3e-4)
        .debugging(seed=seed)
    )
    return with_delays(config, action_delay=action_delay, aware=aware)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description="Delay-aware PPO on damarl/mpe_spread (cooperative navigation)")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--action-delay", type=int, default=1, help="steps, for every agent")
    parser.add_argument("--no-aware", dest="aware", action="store_false", help="hide the pending actions")
    parser.add_argument("--num-env-runners", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--address", default=None, help="an existing Ray cluster (default: local embedded Ray)")
    args = parser.parse_args(argv)

    import ray
    import torch

    torch.set_num_threads(1)
    owns_ray = not ray.is_initialized()
    if owns_ray and args.address:
        ray.init(address=args.address)
    elif owns_ray:
        ray.init(num_cpus=2, include_dashboard=False, configure_logging=False, log_to_driver=False)
    try:
        algo = build_config(args.action_delay, args.aware, args.num_env_runners, args.seed).build_algo()
        print(f"PPO on damarl/mpe_spread, action delay {args.action_delay} step(s), "
              f"{'delay-aware' if args.aware else 'delay-unaware'} agents, observation dims "
              f"{ {m: algo.get_module(m).observation_space.shape[0] for m in sorted(algo.config.policies)} }")
        t0, returns, steps = time.time(), [], 0
        for i in range(1, args.iterations + 1):
            result = algo.train()
            ret = result["env_runners"].get("episode_return_mean", float("nan"))
            steps = int(result["num_env_steps_sampled_lifetime"])
            returns.append(ret)
            print(f"iter {i:3d}  env steps {steps:7d}  team return {ret:8.2f}  wall {time.time() - t0:6.1f} s",
                  flush=True)
        algo.stop()
        wall = time.time() - t0
        summary = {
            "iterations": args.iterations,
            "env_steps": int(steps),
            "first_return": returns[0],
            "last_return": returns[-1],
            "best_return": max(returns),
            "wall_s": wall,
        }
        print(f"summary: {steps} env steps in {wall:.1f} s ({steps / wall:.0f} steps/s); team return "
              f"{returns[0]:.2f} -> {returns[-1]:.2f} (best {max(returns):.2f}); a random policy scores about -79")
        return summary
    finally:
        if owns_ray:
            ray.shutdown()


if __name__ == "__main__":
    main()
