"""How DAMA-DDPG's cost grows: with the number of agents, the delay and the sub-envs per runner.

On cooperative navigation (``damarl/mpe_spread``, N agents and N landmarks, every agent delay-aware,
paper preset, 1 torch thread), per setting:

* sampling: env-steps/s of one lean env runner (``JointEnvRunner``), exploring, one 25-step
  fragment per sub-env per call, its sub-envs stepped batched (the default) and env by env;
* update: ms per joint update of every policy (B = 1024, actor and critic, ``joint_update``);
* the serial cost of 100 env steps (100 steps of sampling + one update) and its two parts, which
  says which term dominates where.

Settings: N = 3, 6, 12, 24 with one policy per agent and with one policy shared by all agents
(k = 1, 8 sub-envs); k = 1, 4, 10 (N = 3: the augmented input x_i widens by 5 per step of delay);
8, 32, 128 sub-envs (N = 3, k = 1; sampling only). Writes ``benchmarks/results/scaling.json``, the
plots ``docs/img/performance/scaling-*.png`` and the section of ``docs/performance.md`` between the
scaling markers.

    .venv/bin/python benchmarks/scaling.py [--sample-steps 4000] [--updates 6]
    .venv/bin/python benchmarks/scaling.py --render-only   # the section and plots from scaling.json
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
IMG = ROOT / "docs" / "img" / "performance"
AGENT_COUNTS = (3, 6, 12, 24)
DELAYS = (1, 4, 10)
SUB_ENVS = (8, 32, 128)


def config(n_agents: int, delay: int, n_envs: int, shared: bool, batched: bool = True):
    from rllib_damarl import with_delays
    from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig

    agents = [f"agent_{i}" for i in range(n_agents)]
    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": n_agents})
        .multi_agent(
            policies=["shared"] if shared else agents,
            policy_mapping_fn=(lambda aid, *a, **k: "shared") if shared else (lambda aid, *a, **k: aid),
        )
        .env_runners(num_env_runners=0, num_envs_per_env_runner=n_envs, rollout_fragment_length=25)
        .training(batched_env_step=batched)
        .debugging(seed=0)
    )
    return with_delays(cfg, action_delay=delay)


def sampling(cfg, n_steps: int) -> float:
    """env-steps/s of one lean runner of ``cfg``, exploring."""
    from rllib_damarl.algorithms.dama_ddpg import JointEnvRunner

    runner = JointEnvRunner(config=cfg)
    try:
        runner.sample()  # warm up
        done, t0 = 0, time.perf_counter()
        while done < n_steps:
            done += runner.sample()[0].env_steps()
        return done / (time.perf_counter() - t0)
    finally:
        runner.stop()


def ms_per_update(cfg, n_updates: int) -> float:
    """The median ms of one joint update of every policy of ``cfg`` (B = 1024)."""
    algo = (
        cfg.training(num_steps_sampled_before_learning_starts=10**9)
        .reporting(min_sample_timesteps_per_iteration=2048)
        .build_algo()
    )
    try:
        algo.train()  # random actions into the buffer, no updates
        learner = algo.learner_group._learner
        batches = [algo.replay_buffer.sample_columns(1024) for _ in range(n_updates + 1)]
        times = []
        for k, b in enumerate(batches):
            t0 = time.perf_counter()
            learner.joint_update([b], timesteps={})
            if k:  # the first one warms up
                times.append(time.perf_counter() - t0)
        return 1000 * float(np.median(times))
    finally:
        algo.stop()


def row(n_agents: int, delay: int, n_envs: int, shared: bool, args, update: bool = True) -> dict:
    out = {"agents": n_agents, "delay": delay, "sub_envs": n_envs, "shared_policy": shared}
    for batched in (True, False):
        key = "sampling_env_steps_per_s" + ("" if batched else "_env_by_env")
        out[key] = round(sampling(config(n_agents, delay, n_envs, shared, batched), args.sample_steps))
    if update:
        out["ms_per_update"] = round(ms_per_update(config(n_agents, delay, n_envs, shared), args.updates), 2)
        sample_ms = 100 / out["sampling_env_steps_per_s"] * 1000
        out["ms_per_100_env_steps"] = {"sampling": round(sample_ms, 2), "update": out["ms_per_update"]}
    print(json.dumps(out), flush=True)
    return out


def measure(args) -> dict:
    import ray
    import torch

    from rllib_damarl.integration.local_ray import start_local_ray

    torch.set_num_threads(1)
    start_local_ray(2, log_to_driver=False)
    try:
        agents = [row(n, 1, 8, shared, args) for shared in (False, True) for n in AGENT_COUNTS]
        delays = [row(3, k, 8, False, args) for k in DELAYS]
        envs = [row(3, 1, n, False, args, update=False) for n in SUB_ENVS]
    finally:
        ray.shutdown()
    return {
        "measured": time.strftime("%Y-%m-%d"),
        "machine": platform.machine(),
        "args": {"sample_steps": args.sample_steps, "updates": args.updates},
        "by_agents": agents,
        "by_delay": delays,
        "by_sub_envs": envs,
    }


def plots(r: dict) -> list[str]:
    from rllib_damarl.analysis.plotting import pyplot

    plt = pyplot()
    IMG.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for shared, style in ((False, "-o"), (True, "--s")):
        rows = [x for x in r["by_agents"] if x["shared_policy"] == shared]
        label = "one shared policy" if shared else "a policy per agent"
        n = [x["agents"] for x in rows]
        axes[0].plot(n, [x["sampling_env_steps_per_s"] for x in rows], style, label=f"sampling, {label}")
        axes[1].plot(n, [x["ms_per_update"] for x in rows], style, label=f"update, {label}")
    axes[0].set(xlabel="agents N", ylabel="env-steps/s (one core)", xscale="log", yscale="log")
    axes[1].set(xlabel="agents N", ylabel="ms per joint update (B=1024)", xscale="log", yscale="log")
    k = [x["delay"] for x in r["by_delay"]]
    axes[2].plot(k, [x["ms_per_100_env_steps"]["sampling"] for x in r["by_delay"]], "-o", label="sampling 100 steps")
    axes[2].plot(k, [x["ms_per_update"] for x in r["by_delay"]], "-s", label="one update")
    axes[2].set(xlabel="action delay k (steps), N=3", ylabel="ms")
    for ax in axes[:2]:
        ax.set_xticks(AGENT_COUNTS, [str(n) for n in AGENT_COUNTS])
        ax.minorticks_off()
    axes[2].set_ylim(bottom=0)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(IMG / "scaling.png", dpi=110)
    plt.close(fig)
    return ["", "![scaling](img/performance/scaling.png)"]


def section(r: dict) -> list[str]:
    a = r["args"]
    lines = [
        f"Measured {r['measured']} on {r['machine']} (one core for the run, 1 torch thread{r.get('note', '')}), "
        f"`.venv/bin/python benchmarks/scaling.py` ({a['sample_steps']} env steps per sampling row, median "
        f"of {a['updates']} updates). Navigation with N agents and N landmarks, k = 1, 8 sub-envs unless "
        "the row says otherwise; sampling is one lean env runner, batched (the default) and env by env; "
        "the update is one joint update of every policy, B = 1024; per 100 env steps the serial loop "
        "pays 100 steps of sampling plus one update.",
        "",
        "| agents | policies | sampling, batched / env by env (env-steps/s) | update (ms) "
        "| per 100 env steps: sampling + update (ms) |",
        "|---|---|---|---|---|",
    ]
    for x in r["by_agents"]:
        t = x["ms_per_100_env_steps"]
        lines.append(
            f"| {x['agents']} | {'1 shared' if x['shared_policy'] else x['agents']} | "
            f"{x['sampling_env_steps_per_s']:,} / {x['sampling_env_steps_per_s_env_by_env']:,} | "
            f"{x['ms_per_update']:.1f} | {t['sampling']:.1f} + {t['update']:.1f} |"
        )
    lines += ["", "| delay k (N = 3) | sampling, batched / env by env | update (ms) | per 100 env steps (ms) |"]
    lines.append("|---|---|---|---|")
    for x in r["by_delay"]:
        t = x["ms_per_100_env_steps"]
        lines.append(
            f"| {x['delay']} | {x['sampling_env_steps_per_s']:,} / {x['sampling_env_steps_per_s_env_by_env']:,} | "
            f"{x['ms_per_update']:.1f} | {t['sampling']:.1f} + {t['update']:.1f} |"
        )
    lines += ["", "| sub-envs per runner (N = 3, k = 1) | sampling, batched / env by env (env-steps/s) |", "|---|---|"]
    for x in r["by_sub_envs"]:
        b, e = x["sampling_env_steps_per_s"], x["sampling_env_steps_per_s_env_by_env"]
        lines.append(f"| {x['sub_envs']} | {b:,} / {e:,} ({b / e:.2f}x) |")
    return lines + plots(r)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-steps", type=int, default=4000)
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--render-only", action="store_true", help="the section and plots from scaling.json")
    parser.add_argument(
        "--beside", default="", help="what ran on the other core, for the record (e.g. a campaign trial)"
    )
    args = parser.parse_args()
    path = ROOT / "benchmarks" / "results" / "scaling.json"
    if args.render_only:
        result = json.loads(path.read_text())
    else:
        result = measure(args)
        if args.beside:
            result["note"] = f"; beside {args.beside} on the other core"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2) + "\n")
    write_section("scaling", section(result), "How the cost grows")


if __name__ == "__main__":
    main()
