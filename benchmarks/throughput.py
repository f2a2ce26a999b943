"""DAMA-DDPG throughput on cooperative navigation (damarl/mpe_spread, 3 agents, k=1, delay-aware,
paper preset, 1 torch thread), the lean and the standard path side by side in one run:

* raw env: env-steps/s of the registered env stepped with random actions in this process;
* sampling: env-steps/s of one env runner with 1 and 8 envs, exploring, one rollout fragment per
  env per ``sample()`` call (as in training): the standard path (RLlib's MultiAgentEnvRunner +
  PendingActions) and the lean path (JointEnvRunner, its sub-envs batched), as ratios to the raw
  env; and the lean path with 8, 32 and 128 envs batched and env by env (``batched_env_step=False``);
* joint update: ms per update of all 3 policies (actor + critic, B=1024), through RLlib's
  ``Learner.update`` (the standard update) and through the learner's ``joint_update``, and, as the
  floor for these losses on this machine, the same update hand-written in plain PyTorch (no RLlib);
* end to end: env-steps/s of a paper-preset training run (8 envs, one update per 100 env steps,
  no evaluation), standard path (MultiAgentEnvRunner + one ``Learner.update`` per batch, the loop
  before the lean path) against the serial lean path (lean + ``joint_update``, ``num_env_runners=0``)
  and the parallel one (``sample_during_update`` with one remote env runner, DAMA-DDPG's default:
  sampling on the second core while the driver updates; and with two); and the two-core limit of
  the paper's protocol from the same run's rows: 100 env steps per update take at least
  max(one update, sampling 100 env steps), so no two-core loop beats ``100 / max(t_update, t_sample(100))``;
* scaling: sampling env-steps/s of the lean path with ``num_env_runners`` = 0, 1, 2.

The rows of each group (raw env and sampling; the three updates; the two training runs) run
interleaved, a chunk of each in turn, so that the machine's drift slows them alike; the remote
runners' rows run one after another. Writes benchmarks/results/throughput.json and the table in
docs/performance.md (between the throughput markers). Compare rows of one run.

    .venv/bin/python benchmarks/throughput.py [--sample-steps 10000] [--updates 60] [--train-steps 20000]
    .venv/bin/python benchmarks/throughput.py --render-only   # the table again from throughput.json
"""

from __future__ import annotations

import argparse
import functools
import json
import platform
import time
from pathlib import Path

import numpy as np
from perf_doc import write_section

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ["agent_0", "agent_1", "agent_2"]


def config(num_envs: int, runner: str = "lean", num_env_runners: int = 0):
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    from rllib_damarl import with_delays
    from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig, JointEnvRunner

    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies=AGENTS, policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs,
            rollout_fragment_length=25,
            env_runner_cls={"lean": JointEnvRunner, "standard": MultiAgentEnvRunner}[runner],
        )
        .debugging(seed=0)
    )
    return with_delays(cfg, action_delay=1)


def standard_update_algo():
    """DAMA-DDPG with the update loop as it was before ``joint_update``: one RLlib
    ``Learner.update`` per joint batch."""
    from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

    from rllib_damarl.algorithms.dama_ddpg import DAMADDPG

    class StandardUpdateDAMADDPG(DAMADDPG):
        def update_learners(self, batches, timesteps):
            return [
                r
                for b in batches
                for r in self.learner_group.update(
                    batch=MultiAgentBatch(
                        {pid: SampleBatch(cols) for pid, cols in b.items()},
                        env_steps=self.config.total_train_batch_size,
                    ),
                    timesteps=timesteps,
                )
            ]

    return StandardUpdateDAMADDPG


def interleaved(chunks: dict, n_steps: int) -> dict[str, float]:
    """name -> env-steps/s of each ``chunks[name]()`` (a callable that runs a chunk and returns its env
    steps), run in turns until each has done ``n_steps``: a machine whose speed drifts (this one
    does, by up to 2x within minutes) then slows every row alike, and the ratios hold."""
    done = dict.fromkeys(chunks, 0)
    took = dict.fromkeys(chunks, 0.0)
    while min(done.values()) < n_steps:
        for name, chunk in chunks.items():
            if done[name] < n_steps:
                t0 = time.perf_counter()
                done[name] += chunk()
                took[name] += time.perf_counter() - t0
    return {name: done[name] / took[name] for name in chunks}


def raw_env_chunk(steps: int = 200):
    """A chunk of ``steps`` random-action steps of the registered env, in this process."""
    from rllib_damarl import MPEEnv

    env = MPEEnv("spread")
    rng = np.random.default_rng(0)
    env.reset(seed=0)

    def chunk() -> int:
        for _ in range(steps):
            _, _, _, trunc, _ = env.step({a: rng.uniform(0, 1, 5).astype(np.float32) for a in AGENTS})
            if trunc["__all__"]:
                env.reset()
        return steps

    return chunk


BATCH_ENVS = (8, 32, 128)  # sub-envs per runner of the batched-or-not rows


def sampling_env_steps_per_s(n_steps: int) -> dict[str, float]:
    """The raw env and one env runner per (path, envs), exploring with one rollout fragment per env
    per ``sample()`` call (as in training), interleaved."""
    runners = {
        f"{runner}_{n}": config(n, runner).env_runner_cls(config=config(n, runner))
        for n in (1, 8)
        for runner in ("standard", "lean")
    }
    for n in BATCH_ENVS:
        for batched in (True, False):
            cfg = config(n, "lean").training(batched_env_step=batched)
            runners[f"lean_{n}_{'batched' if batched else 'per_env'}"] = cfg.env_runner_cls(config=cfg)
    try:
        chunks = {"raw": raw_env_chunk()}
        for name, r in runners.items():
            r.sample()  # warm up
            chunks[name] = lambda r=r: sum(len(e) for e in r.sample())
        return interleaved(chunks, n_steps)
    finally:
        for r in runners.values():
            r.stop()


def ms_per_update(n_updates: int) -> dict[str, float]:
    from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

    algo = (
        config(8)
        .training(num_steps_sampled_before_learning_starts=10**9)
        .reporting(min_sample_timesteps_per_iteration=5000)
        .build_algo()
    )
    try:
        algo.train()  # fills the joint replay buffer (random actions, no updates)
        learner = algo.learner_group._learner
        batches = [algo.replay_buffer.sample_columns(1024) for _ in range(n_updates)]
        plain = plain_torch_update()
        times = {"Learner.update": [], "joint_update": [], "plain PyTorch": []}
        for k, b in enumerate(batches):  # interleaved, so that all three see the same machine
            ma_batch = MultiAgentBatch({pid: SampleBatch(cols) for pid, cols in b.items()}, env_steps=1024)
            t0 = time.perf_counter()
            algo.learner_group.update(batch=ma_batch)
            t1 = time.perf_counter()
            learner.joint_update([b], timesteps={})
            t2 = time.perf_counter()
            plain(k)
            t3 = time.perf_counter()
            if k >= 5:  # warm-up
                times["Learner.update"].append(t1 - t0)
                times["joint_update"].append(t2 - t1)
                times["plain PyTorch"].append(t3 - t2)
        return {k: 1000 * float(np.median(v)) for k, v in times.items()}
    finally:
        algo.stop()


def mlp(i: int, o: int):
    """A 2x64 ReLU network, as the paper preset's actors and critics."""
    import torch.nn as nn

    return nn.Sequential(nn.Linear(i, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, o))


def squash(pre):
    """tanh squashed into [0, 1] (MPE's Box(0, 1) actions)."""
    import torch

    return (torch.tanh(pre) + 1.0) * 0.5


def random_batches(batch: int, n: int, obs_w: int, act_w: int, count: int = 8) -> list[tuple]:
    """``count`` fixed random joint batches (x, a, r, x'): (B, n, obs_w), (B, n, act_w), (B, n), (B, n, obs_w)."""
    import torch

    g = torch.Generator().manual_seed(0)
    return [
        (
            torch.randn(batch, n, obs_w, generator=g),
            torch.rand(batch, n, act_w, generator=g),
            torch.randn(batch, n, generator=g),
            torch.randn(batch, n, obs_w, generator=g),
        )
        for _ in range(count)
    ]


def plain_torch_update(batch: int = 1024):
    """The same losses hand-written in plain PyTorch, CleanRL style (3 agents, x_i of width 23,
    Box(5) actions, 2x64 nets, centralized critics, fused Adam, global-norm clipping 0.5, soft
    target updates): what these tensor ops cost here without any framework. Returns ``update(k)``,
    one update on the k-th of 8 fixed random batches."""
    import copy

    import torch
    import torch.nn as nn
    import torch.nn.functional as F

    n, obs_w, act_w = 3, 23, 5
    actors = [mlp(obs_w, act_w) for _ in range(n)]
    critics = [mlp(n * (obs_w + act_w), 1) for _ in range(n)]
    t_actors, t_critics = copy.deepcopy(actors), copy.deepcopy(critics)
    a_opt = [torch.optim.Adam(m.parameters(), lr=0.01, fused=True) for m in actors]
    c_opt = [torch.optim.Adam(m.parameters(), lr=0.01, fused=True) for m in critics]
    data = random_batches(batch, n, obs_w, act_w)

    def update(x, a, r, x2):  # x, x2: (B, n, obs_w); a: (B, n, act_w); r: (B, n)
        with torch.no_grad():
            a2 = torch.stack([squash(t_actors[i](x2[:, i])) for i in range(n)], 1)
            z2 = torch.cat([x2.flatten(1), a2.flatten(1)], -1)  # (B, n * (obs_w + act_w))
        z = torch.cat([x.flatten(1), a.flatten(1)], -1)
        for i in range(n):
            with torch.no_grad():
                y = r[:, i] + 0.95 * t_critics[i](z2).squeeze(-1)  # (B,)
            critic_loss = F.mse_loss(critics[i](z).squeeze(-1), y)
            c_opt[i].zero_grad()
            critic_loss.backward()
            nn.utils.clip_grad_norm_(critics[i].parameters(), 0.5)
            c_opt[i].step()
            pre = actors[i](x[:, i])
            a_pi = torch.cat([a[:, :i], squash(pre).unsqueeze(1), a[:, i + 1 :]], 1)
            actor_loss = -critics[i](torch.cat([x.flatten(1), a_pi.flatten(1)], -1)).mean() + 1e-3 * (pre**2).mean()
            a_opt[i].zero_grad()
            actor_loss.backward()
            nn.utils.clip_grad_norm_(actors[i].parameters(), 0.5)
            a_opt[i].step()
        with torch.no_grad():
            for net, target in zip(actors + critics, t_actors + t_critics):
                torch._foreach_lerp_(list(target.parameters()), list(net.parameters()), 0.01)

    return lambda k: update(*data[k % len(data)])


# The training rows: path -> remote env runners (the parallel ones sample during updates).
PARALLEL_ROWS = {"standard": 0, "lean": 0, "lean_parallel": 1, "lean_parallel_2": 2}


def training_env_steps_per_s(n_steps: int) -> dict[str, float]:
    """The training runs (standard, lean serial, lean parallel), one iteration (about 1,000 env
    steps) each in turn. A parallel iteration ends with a fragment in flight; its chunk waits for it
    (collected for the next iteration), so it gets no sampling done while another row runs."""
    algos = {}
    try:
        for path, runners in PARALLEL_ROWS.items():
            cfg = config(8, path.split("_")[0], num_env_runners=runners)
            cfg = cfg.reporting(min_sample_timesteps_per_iteration=1000)
            if path.startswith("lean_parallel"):
                cfg = cfg.training(sample_during_update=True)
            algos[path] = standard_update_algo()(config=cfg) if path == "standard" else cfg.build_algo()
        steps = {
            path: algo.train()["env_runners"]["num_env_steps_sampled_lifetime"]  # warm-up (random steps)
            for path, algo in algos.items()
        }

        def iteration(path: str) -> int:
            algo = algos[path]
            before, steps[path] = steps[path], algo.train()["env_runners"]["num_env_steps_sampled_lifetime"]
            if path.startswith("lean_parallel"):
                algo._arrived = algo._in_flight_fragments()
            return steps[path] - before

        return interleaved({path: functools.partial(iteration, path) for path in algos}, n_steps)
    finally:
        for algo in algos.values():
            algo.stop()


def scaling_env_steps_per_s(num_env_runners: int, n_steps: int) -> float:
    from ray.rllib.execution.rollout_ops import synchronous_parallel_sample

    algo = config(8, "lean", num_env_runners).build_algo()
    try:

        def sample():
            return sum(
                len(s)
                for s in synchronous_parallel_sample(
                    worker_set=algo.env_runner_group, concat=True, _uses_new_env_runners=True
                )
            )

        sample()
        done, t0 = 0, time.perf_counter()
        while done < n_steps:
            n = sample()
            if n == 0:
                raise RuntimeError(f"no samples from {num_env_runners} env runner(s) (a runner failed?)")
            done += n
        return done / (time.perf_counter() - t0)
    finally:
        algo.stop()


def measure(args) -> dict:
    import ray
    import torch

    from rllib_damarl.integration.local_ray import start_local_ray

    torch.set_num_threads(1)
    # 4 logical CPUs on the 2 cores: the parallel training rows keep 3 remote env runners alive at once
    # (1 + 2), each asking for one CPU; the rows run in turns, so at most one of them samples at a time.
    start_local_ray(4, log_to_driver=False)
    try:
        sampling = sampling_env_steps_per_s(args.sample_steps)
        raw_mean = sampling.pop("raw")
        update_ms = ms_per_update(args.updates)
        training = training_env_steps_per_s(args.train_steps)
        scaling = {k: scaling_env_steps_per_s(k, args.sample_steps) for k in (0, 1, 2)}
    finally:
        ray.shutdown()
    # What no serial sampler can beat on this machine today: the raw env, plus the plain-PyTorch update
    # once per 100 env steps (the paper preset's replay ratio).
    bound = 1.0 / (1.0 / raw_mean + update_ms["plain PyTorch"] / 1000.0 / 100)
    # On two cores, sampling and updating at once: 100 env steps per update, each side on its core.
    sample_100_ms = 100 / sampling["lean_8"] * 1000
    two_core_limit = 100 / max(update_ms["joint_update"], sample_100_ms) * 1000
    return {
        "measured": time.strftime("%Y-%m-%d"),
        "machine": platform.machine(),
        "args": {"sample_steps": args.sample_steps, "updates": args.updates, "train_steps": args.train_steps},
        "raw_env_steps_per_s": round(raw_mean),
        "sampling_env_steps_per_s": {k: round(v) for k, v in sampling.items()},
        "sampling_over_raw": {k: round(v / raw_mean, 3) for k, v in sampling.items()},
        "ms_per_joint_update_B1024_3_policies": {k: round(v, 2) for k, v in update_ms.items()},
        "training_env_steps_per_s": {k: round(v) for k, v in training.items()},
        "training_speedup": round(training["lean"] / training["standard"], 2),
        "training_bound_env_steps_per_s": round(bound),
        "training_bound_over_standard": round(bound / training["standard"], 2),
        "sampling_env_steps_per_s_by_num_env_runners": {str(k): round(v) for k, v in scaling.items()},
        "two_core_limit_env_steps_per_s": round(two_core_limit),
        "two_core_limit_terms_ms": {
            "update": round(update_ms["joint_update"], 2),
            "sample_100": round(sample_100_ms, 2),
        },
        "parallel_over_two_core_limit": round(training["lean_parallel"] / two_core_limit, 2),
        "parallel_over_serial": round(training["lean_parallel"] / training["lean"], 2),
    }


def table(r: dict) -> list[str]:
    """The docs table of one measurement (``throughput.json``)."""
    a, raw = r["args"], r["raw_env_steps_per_s"]
    sampling, update_ms = r["sampling_env_steps_per_s"], r["ms_per_joint_update_B1024_3_policies"]
    training, scaling = r["training_env_steps_per_s"], r["sampling_env_steps_per_s_by_num_env_runners"]
    lines = [
        f"Measured {r['measured']} on {r['machine']} (2 cores, 1 torch thread), "
        f"`.venv/bin/python benchmarks/throughput.py` ({a['sample_steps']} env steps per sampling row, "
        f"median of {a['updates'] - 5} interleaved updates, {a['train_steps']} env steps per training row).",
        "",
        "| what | standard path | lean path (DAMA-DDPG's) |",
        "|---|---|---|",
        f"| raw `damarl/mpe_spread`, random actions | {raw:,.0f} env-steps/s | |",
    ]
    for n in (1, 8):
        s, lean = sampling[f"standard_{n}"], sampling[f"lean_{n}"]
        lines.append(
            f"| sampling, {n} env(s) per runner | {s:,.0f} env-steps/s ({s / raw:.2f}x raw) | "
            f"{lean:,.0f} env-steps/s ({lean / raw:.2f}x raw) |"
        )
    lines.append(
        f"| joint update, 3 policies (actor + critic), B=1024 | {update_ms['Learner.update']:.1f} ms "
        f"(`Learner.update`) | {update_ms['joint_update']:.1f} ms (`joint_update`) |"
    )
    lines.append(
        f"| the same update hand-written in plain PyTorch (the floor) | | {update_ms['plain PyTorch']:.1f} ms |"
    )
    lines.append(
        f"| training, serial loop, paper preset, 8 envs, updates included | {training['standard']:,.0f} env-steps/s | "
        f"{training['lean']:,.0f} env-steps/s ({r['training_speedup']:.2f}x) |"
    )
    lines.append(
        f"| bound: the raw env + the plain-PyTorch update per 100 env steps | | "
        f"{r['training_bound_env_steps_per_s']:,.0f} env-steps/s "
        f"({r['training_bound_over_standard']:.2f}x the standard path) |"
    )
    lines.append(
        "| sampling by `num_env_runners` = 0 / 1 / 2 (8 envs each) | | "
        + " / ".join(f"{scaling[str(k)]:,.0f}" for k in (0, 1, 2))
        + " env-steps/s |"
    )
    if "two_core_limit_env_steps_per_s" not in r:  # a measurement from before these rows
        return lines
    for n in BATCH_ENVS:
        per_env, batched = sampling[f"lean_{n}_per_env"], sampling[f"lean_{n}_batched"]
        lines.append(
            f"| lean sampling, {n} envs: env by env / batched (the default) | | {per_env:,.0f} / "
            f"{batched:,.0f} env-steps/s ({batched / per_env:.2f}x) |"
        )
    terms = r["two_core_limit_terms_ms"]
    lines.append(
        f"| two-core limit: 100 / max(update {terms['update']:.1f} ms, sampling 100 env steps "
        f"{terms['sample_100']:.1f} ms) | | {r['two_core_limit_env_steps_per_s']:,.0f} env-steps/s |"
    )
    lines.append(
        f"| training, the default: `sample_during_update`, 1 remote env runner | | "
        f"{training['lean_parallel']:,.0f} env-steps/s "
        f"({r['parallel_over_serial']:.2f}x the serial lean path, {r['parallel_over_two_core_limit']:.2f}x the "
        "two-core limit) |"
    )
    if "lean_parallel_2" in training:
        lines.append(
            f"| training, `sample_during_update`, 2 remote env runners (8 envs each) | | "
            f"{training['lean_parallel_2']:,.0f} env-steps/s |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-steps", type=int, default=10000)
    parser.add_argument("--updates", type=int, default=60)
    parser.add_argument("--train-steps", type=int, default=20000)
    parser.add_argument(
        "--render-only",
        action="store_true",
        help="rewrite the docs table from benchmarks/results/throughput.json, measuring nothing",
    )
    args = parser.parse_args()
    path = ROOT / "benchmarks" / "results" / "throughput.json"
    if args.render_only:
        result = json.loads(path.read_text())
    else:
        result = measure(args)
        print(json.dumps(result, indent=1))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=2) + "\n")
    write_section("throughput", table(result), "DAMA-DDPG sampling and learning")


if __name__ == "__main__":
    main()
