"""The main job (``make demo``): DAMA-DDPG on cooperative navigation through a 1-step action delay.

Trains the paper's algorithm (paper preset) on ``damarl/mpe_spread`` (3 agents, 25-step episodes,
every action delayed by ``--action-delay`` steps, delay-aware unless ``--no-aware``) for
``--env-steps`` env steps on a local embedded Ray (or ``--address``), printing one line per
iteration with a greedy evaluation every ``--eval-every`` env steps. At the end it saves a checkpoint
(``<out>/checkpoint``), the learning curve (``<out>/learning_curve.png`` and ``.json``) and the
summary (``<out>/summary.json``), and prints the summary. A random policy scores about -79, doing
nothing about -76 (``RANDOM_POLICY_RETURN``, ``IDLE_POLICY_RETURN``).

    python -m rllib_damarl.demo [--env-steps 150000] [--action-delay 1] [--no-aware] [--out results/demo]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import ray
import torch

from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig
from rllib_damarl.analysis.plotting import pyplot
from rllib_damarl.integration.local_ray import start_local_ray
from rllib_damarl.integration.with_delays import with_delays

AGENTS = ["agent_0", "agent_1", "agent_2"]
RANDOM_POLICY_RETURN = -79  # team return per episode of uniform random actions (tests/test_readme.py measures it)
IDLE_POLICY_RETURN = -76  # ... and of the no-op action in every step


def build_config(action_delay: int, aware: bool, env_steps: int, num_env_runners: int | None, seed: int):
    """The demo's config; ``num_env_runners`` None keeps the config's default (one remote env runner,
    sampling while the learner updates: what a two-core user gets)."""
    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": 3, "max_cycles": 25})
        .multi_agent(policies=AGENTS, policy_mapping_fn=lambda aid, *args, **kwargs: aid)
        .env_runners(
            num_envs_per_env_runner=8, **({} if num_env_runners is None else {"num_env_runners": num_env_runners})
        )
        .training(exploration_anneal_timesteps=env_steps)
        .evaluation(
            evaluation_duration=50,
            evaluation_duration_unit="episodes",
            evaluation_num_env_runners=0,
            evaluation_config=DAMADDPGConfig.overrides(explore=False, num_envs_per_env_runner=1),
        )
        .reporting(min_sample_timesteps_per_iteration=5000)
        .debugging(seed=seed)
    )
    return with_delays(config, action_delay=action_delay, aware=aware)


def sampling(algo) -> str:
    """How the algorithm samples, in words."""
    n = algo.config.num_env_runners
    runners = f"{n} remote env runner{'s' * (n != 1)}"
    if algo.config.samples_during_update:
        return f"sampling during updates ({runners})"
    return "serial: sample, then update" + (f" ({runners})" if n else "")


def plot_curve(curve: list[dict], title: str, path: Path) -> None:
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(
        [c["env_steps"] for c in curve], [c["train_return"] for c in curve], label="training (exploring)", alpha=0.6
    )
    ev = [c for c in curve if c.get("eval_return") is not None]
    ax.plot([c["env_steps"] for c in ev], [c["eval_return"] for c in ev], "o-", label="greedy evaluation")
    ax.axhline(RANDOM_POLICY_RETURN, color="grey", ls=":", label="random policy")
    ax.set_xlabel("env steps")
    ax.set_ylabel("team return per episode")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description="DAMA-DDPG on damarl/mpe_spread with a delayed world")
    parser.add_argument("--env-steps", type=int, default=150_000)
    parser.add_argument("--action-delay", type=int, default=1, help="steps, for every agent")
    parser.add_argument("--no-aware", dest="aware", action="store_false", help="MA: hide the pending actions")
    parser.add_argument("--eval-every", type=int, default=25_000)
    parser.add_argument(
        "--num-env-runners",
        type=int,
        default=None,
        help="remote env runners (default: DAMADDPGConfig's, one, sampling while the learner updates; "
        "0: the paper's serial loop in this process)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="results/demo")
    parser.add_argument("--address", default=None, help="an existing Ray cluster (default: local embedded Ray)")
    args = parser.parse_args(argv)

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    owns_ray = not ray.is_initialized()
    if owns_ray and args.address:
        ray.init(address=args.address)
    elif owns_ray:
        start_local_ray(2, log_to_driver=False)
    try:
        algo = build_config(args.action_delay, args.aware, args.env_steps, args.num_env_runners, args.seed).build_algo()
        variant = "DAMA" if args.aware else "MA"
        print(
            f"{variant}-DDPG on damarl/mpe_spread, action delay {args.action_delay} step(s), "
            f"actor inputs { {m: algo.get_module(m).observation_space.shape[0] for m in AGENTS} }, {sampling(algo)}",
            flush=True,
        )
        t0, curve, steps, next_eval = time.time(), [], 0, args.eval_every
        while steps < args.env_steps:
            result = algo.train()
            steps = int(result["env_runners"]["num_env_steps_sampled_lifetime"])
            row = {
                "env_steps": steps,
                "train_return": result["env_runners"].get("episode_return_mean"),
                "critic_loss": result.get("learners", {}).get("agent_0", {}).get("critic_loss"),
                "eval_return": None,
                "wall_s": round(time.time() - t0, 1),
            }
            if steps >= next_eval or steps >= args.env_steps:
                row["eval_return"] = algo.evaluate()["env_runners"]["episode_return_mean"]
                next_eval += args.eval_every
            curve.append(row)
            ev = f"  greedy eval {row['eval_return']:8.2f}" if row["eval_return"] is not None else ""
            print(
                f"iter {len(curve):3d}  env steps {steps:7d}  train return {row['train_return']:8.2f}{ev}  "
                f"wall {row['wall_s']:6.1f} s",
                flush=True,
            )
        checkpoint = algo.save_to_path(str((out / "checkpoint").resolve()))
        algo.stop()
        wall = time.time() - t0
        (out / "learning_curve.json").write_text(json.dumps(curve, indent=1))
        plot_curve(curve, f"{variant}-DDPG, cooperative navigation, k={args.action_delay}", out / "learning_curve.png")
        evals = [c["eval_return"] for c in curve if c["eval_return"] is not None]
        summary = {
            "variant": variant,
            "action_delay": args.action_delay,
            "seed": args.seed,
            "sampling": sampling(algo),
            "env_steps": steps,
            "first_eval_return": evals[0],
            "final_eval_return": evals[-1],
            "best_eval_return": max(evals),
            "wall_s": round(wall, 1),
            "checkpoint": str(checkpoint),
            "plot": str(out / "learning_curve.png"),
        }
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(
            f"summary: {steps} env steps in {wall:.0f} s ({steps / wall:.0f} steps/s); greedy team return "
            f"{evals[0]:.2f} -> {evals[-1]:.2f} (best {max(evals):.2f}; random policy about {RANDOM_POLICY_RETURN})\n"
            f"checkpoint: {checkpoint}\nlearning curve: {out / 'learning_curve.png'}",
            flush=True,
        )
        return summary
    finally:
        if owns_ray:
            ray.shutdown()


if __name__ == "__main__":
    main()
