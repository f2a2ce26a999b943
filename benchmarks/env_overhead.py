"""Env-steps/s of each registered MPE task: raw (stepped by MPEStep, the default), stepped by mpe2
itself (``fast_step=False``), and wrapped in DelayedMultiAgentEnv (k=3 for every agent, MPEStep),
in one process, interleaved, with actions drawn in advance. Writes benchmarks/results/env_overhead.json
and the table in docs/performance.md (between the env-overhead markers).

    .venv/bin/python benchmarks/env_overhead.py [--steps 20000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
from perf_doc import write_section
from ray.tune.registry import ENV_CREATOR, _global_registry

from rllib_damarl import DelayedMultiAgentEnv
from rllib_damarl.envs import MPE_ENVS

ROOT = Path(__file__).resolve().parents[1]


def steps_per_second(env, actions, n_steps: int) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    seed = 1
    for i in range(n_steps):
        _, _, term, trunc, _ = env.step(actions[i % len(actions)])
        if term["__all__"] or trunc["__all__"]:
            env.reset(seed=seed)
            seed += 1
    return n_steps / (time.perf_counter() - t0)


def measure(name: str, n_steps: int, repeats: int) -> dict:
    make = _global_registry.get(ENV_CREATOR, name)
    raw = make({})
    by_mpe2 = make({"fast_step": False})
    wrapped = DelayedMultiAgentEnv(make({}), action_delay=3)
    rng = np.random.default_rng(0)
    actions = [
        {a: rng.uniform(0, 1, raw.action_spaces[a].shape).astype(np.float32) for a in raw.possible_agents}
        for _ in range(1000)
    ]
    raw_runs, mpe2_runs, wrapped_runs = [], [], []
    for _ in range(repeats):  # interleaved, so drifts in machine load hit all alike
        raw_runs.append(steps_per_second(raw, actions, n_steps))
        mpe2_runs.append(steps_per_second(by_mpe2, actions, n_steps))
        wrapped_runs.append(steps_per_second(wrapped, actions, n_steps))
    raw_sps, wrapped_sps = float(np.median(raw_runs)), float(np.median(wrapped_runs))
    mpe2_sps = float(np.median(mpe2_runs))
    return {
        "env": name,
        "agents": len(raw.possible_agents),
        "mpe2_step_steps_per_s": round(mpe2_sps),
        "raw_steps_per_s": round(raw_sps),
        "mpe_step_speedup": round(raw_sps / mpe2_sps, 2),
        "wrapped_k3_steps_per_s": round(wrapped_sps),
        "overhead_pct": round(100 * (raw_sps / wrapped_sps - 1), 1),
    }


def write_docs(rows: list[dict], n_steps: int, repeats: int) -> None:
    lines = [
        f"Measured {time.strftime('%Y-%m-%d')} on {platform.processor() or platform.machine()} "
        f"(2 cores), Python {platform.python_version()}, {n_steps} steps x {repeats} interleaved repeats, "
        "median; `.venv/bin/python benchmarks/env_overhead.py`.",
        "",
        "| env | agents | mpe2's step (`fast_step=False`) env-steps/s | raw env (`MPEStep`) env-steps/s "
        "| wrapped (k=3 every agent) env-steps/s | wrapper overhead |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| `{r['env']}` | {r['agents']} | {r['mpe2_step_steps_per_s']:,} | "
            f"{r['raw_steps_per_s']:,} ({r['mpe_step_speedup']:.1f}x) | "
            f"{r['wrapped_k3_steps_per_s']:,} | {r['overhead_pct']:+.1f}% |"
        )
    write_section("env-overhead", lines, "Delayed-env wrapper overhead")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rows = [measure(name, args.steps, args.repeats) for name in sorted(MPE_ENVS)]
    for r in rows:
        print(r)
    out = ROOT / "benchmarks" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "env_overhead.json").write_text(json.dumps(rows, indent=2) + "\n")
    write_docs(rows, args.steps, args.repeats)


if __name__ == "__main__":
    main()
