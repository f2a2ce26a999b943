"""DAMA-DDPG throughput on cooperative navigation (damarl/mpe_spread, 3 agents, k=1, delay-aware):

* sampling: env-steps/s of RLlib's env runner with our pipeline (delayed env + PendingActions +
  the DAMA-DDPG actor, exploring) for 1 and 8 envs per runner, against the raw env stepped with
  random actions in the same process;
* learning: milliseconds per joint learner update (all 3 policies, actor + critic, B=1024).

Writes benchmarks/results/throughput.json and the table in docs/performance.md (between the
throughput markers).

    .venv/bin/python benchmarks/throughput.py [--sample-steps 20000] [--updates 100]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from perf_doc import write_section

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ["agent_0", "agent_1", "agent_2"]


def config(num_envs: int):
    from rllib_damarl import with_delays
    from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig

    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies=set(AGENTS), policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=num_envs, rollout_fragment_length=25)
        .debugging(seed=0)
    )
    return with_delays(cfg, action_delay=1)


def raw_env_steps_per_s(n_steps: int) -> float:
    from rllib_damarl import MPEEnv

    env = MPEEnv("spread")
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, _, trunc, _ = env.step({a: rng.uniform(0, 1, 5).astype(np.float32) for a in AGENTS})
        if trunc["__all__"]:
            env.reset()
    return n_steps / (time.perf_counter() - t0)


def pipeline_env_steps_per_s(num_envs: int, n_steps: int) -> float:
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    runner = MultiAgentEnvRunner(config=config(num_envs))
    try:
        runner.sample()  # warm up
        done, t0 = 0, time.perf_counter()
        while done < n_steps:  # as in training: one rollout fragment per env per call
            done += sum(len(e) for e in runner.sample())
        return done / (time.perf_counter() - t0)
    finally:
        runner.stop()


def ms_per_update(n_updates: int) -> float:
    algo = config(8).training(num_steps_sampled_before_learning_starts=10**9).reporting(
        min_sample_timesteps_per_iteration=5000).build_algo()
    try:
        algo.train()  # fills the joint replay buffer (random actions, no updates)
        batches = [algo.replay_buffer.sample(1024) for _ in range(n_updates + 5)]
        for b in batches[:5]:
            algo.learner_group.update(batch=b)
        times = []
        for b in batches[5:]:
            t0 = time.perf_counter()
            algo.learner_group.update(batch=b)
            times.append(time.perf_counter() - t0)
        return 1000 * float(np.median(times))
    finally:
        algo.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-steps", type=int, default=20000)
    parser.add_argument("--updates", type=int, default=100)
    args = parser.parse_args()

    import ray
    import torch

    torch.set_num_threads(1)
    ray.init(num_cpus=2, include_dashboard=False, configure_logging=False, log_to_driver=False)
    try:
        raw = raw_env_steps_per_s(args.sample_steps)
        rows = {n: pipeline_env_steps_per_s(n, args.sample_steps) for n in (1, 8)}
        update_ms = ms_per_update(args.updates)
    finally:
        ray.shutdown()
    result = {
        "raw_env_steps_per_s": round(raw),
        "pipeline_env_steps_per_s": {str(n): round(v) for n, v in rows.items()},
        "pipeline_over_raw": {str(n): round(v / raw, 3) for n, v in rows.items()},
        "ms_per_joint_update_B1024_3_agents": round(update_ms, 2),
    }
    print(json.dumps(result, indent=1))
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "throughput.json").write_text(json.dumps(result, indent=2) + "\n")

    lines = [
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.machine()} (2 cores, 1 torch thread), "
        f"`.venv/bin/python benchmarks/throughput.py` ({args.sample_steps} env steps per row, "
        f"median of {args.updates} updates).",
        "",
        "| what | value |",
        "|---|---|",
        f"| raw `damarl/mpe_spread`, random actions | {raw:,.0f} env-steps/s |",
    ]
    for n, v in rows.items():
        lines.append(f"| env runner, delayed env + PendingActions + DAMA-DDPG actor, {n} env(s) | "
                     f"{v:,.0f} env-steps/s ({v / raw:.2f}x raw) |")
    lines.append(f"| joint learner update, 3 policies (actor + critic), B=1024 | {update_ms:.1f} ms |")
    write_section("throughput", lines, "DAMA-DDPG sampling and learning")


if __name__ == "__main__":
    main()
