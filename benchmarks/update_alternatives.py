"""Two ways to a faster joint update that DAMA-DDPG does not use, measured: ``torch.compile`` and
bfloat16 on the CPU's AMX units. 1 torch thread, navigation's shapes (3 agents, x_i of width 23,
Box(5) actions, 2x64 nets, centralized critics, B=1024):

* matrix product roofline: GFLOP/s of a 512x512 product in float32 and in bfloat16;
* three critics' forward and backward on B=1024, in float32 and under
  ``torch.autocast("cpu", dtype=torch.bfloat16)``;
* the whole update written framework-free (the paper's losses, one backward: the actor losses see
  the critics through detached weights, so each loss reaches its own networks only; fused Adam,
  global-norm clipping, soft target updates), eager and with its losses ``torch.compile``-d
  (inductor; forward and backward compiled).

The rows of each group run interleaved (a chunk of each in turn: this machine's speed drifts);
medians. Writes benchmarks/results/update_alternatives.json and the table in docs/performance.md.

    .venv/bin/python benchmarks/update_alternatives.py [--updates 60]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
from perf_doc import write_section
from throughput import mlp, random_batches, squash
from torch.func import functional_call

ROOT = Path(__file__).resolve().parents[1]
N, OBS_W, ACT_W, B = 3, 23, 5, 1024


def median_ms(calls: dict, repeats: int, warmup: int = 10) -> dict[str, float]:
    """name -> median ms of ``calls[name](k)``, the calls interleaved."""
    for k in range(warmup):
        for f in calls.values():
            f(k)
    times = {name: [] for name in calls}
    for k in range(repeats):
        for name, f in calls.items():
            t0 = time.perf_counter()
            f(k)
            times[name].append(time.perf_counter() - t0)
    return {name: 1000 * float(np.median(v)) for name, v in times.items()}


def matmul_gflops(repeats: int = 200) -> dict[str, float]:
    a, b = torch.randn(512, 512), torch.randn(512, 512)
    pairs = {str(dt).removeprefix("torch."): (a.to(dt), b.to(dt)) for dt in (torch.float32, torch.bfloat16)}
    ms = median_ms({name: (lambda k, p=p: p[0] @ p[1]) for name, p in pairs.items()}, repeats)
    return {name: 2 * 512**3 / (t / 1000) / 1e9 for name, t in ms.items()}


def critics_fwd_bwd(repeats: int) -> dict[str, float]:
    critics = [mlp(N * (OBS_W + ACT_W), 1) for _ in range(N)]
    z = torch.randn(B, N * (OBS_W + ACT_W))

    def run(bf16: bool):
        def f(k):
            for c in critics:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                    q = c(z)
                q.float().pow(2).mean().backward()

        return f

    return median_ms({"float32": run(False), "bfloat16 autocast": run(True)}, repeats)


def framework_free_update():
    """(losses(x, a, r, x2), step(losses) -> update(k)): the update on 8 fixed random batches."""
    actors = [mlp(OBS_W, ACT_W) for _ in range(N)]
    critics = [mlp(N * (OBS_W + ACT_W), 1) for _ in range(N)]
    targets = copy.deepcopy(actors + critics)
    t_actors, t_critics = targets[:N], targets[N:]
    nets = actors + critics
    opt = torch.optim.Adam([p for m in nets for p in m.parameters()], lr=0.01, fused=True)
    data = random_batches(B, N, OBS_W, ACT_W)

    def losses(x, a, r, x2):  # x, x2: (B, N, OBS_W); a: (B, N, ACT_W); r: (B, N)
        with torch.no_grad():  # y_i = r_i + gamma * Q'_i(x', mu'(x'))
            a2 = torch.stack([squash(t_actors[i](x2[:, i])) for i in range(N)], 1)
            z2 = torch.cat([x2.flatten(1), a2.flatten(1)], -1)  # (B, N * (OBS_W + ACT_W))
            y = torch.stack([r[:, i] + 0.95 * t_critics[i](z2).squeeze(-1) for i in range(N)])  # (N, B)
        z = torch.cat([x.flatten(1), a.flatten(1)], -1)
        q = torch.stack([critics[i](z).squeeze(-1) for i in range(N)])  # (N, B)
        loss = ((q - y) ** 2).mean(1).sum()
        for i in range(N):  # J_i = -Q_i(x, a with a_i := mu_i(x_i)) through the critic's detached weights
            pre = actors[i](x[:, i])
            a_pi = torch.cat([a[:, :i], squash(pre).unsqueeze(1), a[:, i + 1 :]], 1)
            frozen = {name: p.detach() for name, p in critics[i].named_parameters()}
            q_pi = functional_call(critics[i], frozen, (torch.cat([x.flatten(1), a_pi.flatten(1)], -1),))
            loss = loss - q_pi.mean() + 1e-3 * (pre**2).mean()
        return loss

    def step(loss_fn):
        def update(k):
            loss = loss_fn(*data[k % len(data)])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            for m in nets:
                nn.utils.clip_grad_norm_(m.parameters(), 0.5)
            opt.step()
            with torch.no_grad():
                torch._foreach_lerp_(
                    [p for m in targets for p in m.parameters()], [p for m in nets for p in m.parameters()], 0.01
                )

        return update

    return losses, step


def updates(repeats: int) -> tuple[dict[str, float], float]:
    losses, step = framework_free_update()
    compiled = step(torch.compile(losses, dynamic=False))
    t0 = time.perf_counter()
    compiled(0)
    compile_s = time.perf_counter() - t0
    return median_ms({"eager": step(losses), "torch.compile": compiled}, repeats), compile_s


def render(r: dict) -> list[str]:
    m, c, u = r["matmul_gflops"], r["critics_ms"], r["update_ms"]
    return [
        f"Measured {r['date']} on {r['machine']}, `.venv/bin/python benchmarks/update_alternatives.py` "
        f"(medians of {r['repeats']} interleaved calls).",
        "",
        "| what | float32 / eager | the alternative |",
        "|---|---|---|",
        f"| 512x512 matrix product | {m['float32']:,.0f} GFLOP/s | {m['bfloat16']:,.0f} GFLOP/s (bfloat16, AMX) |",
        f"| 3 critics' forward + backward, B=1024 | {c['float32']:.2f} ms | {c['bfloat16 autocast']:.2f} ms "
        "(bfloat16 autocast) |",
        f"| the whole update, framework-free | {u['eager']:.2f} ms | {u['torch.compile']:.2f} ms (`torch.compile`, "
        f"{r['compile_s']:.0f} s to compile) |",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=60)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    update_ms, compile_s = updates(args.updates)
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()} ({os.cpu_count()} cores, {torch.get_num_threads()} torch thread)",
        "repeats": args.updates,
        "matmul_gflops": matmul_gflops(),
        "critics_ms": critics_fwd_bwd(args.updates),
        "update_ms": update_ms,
        "compile_s": compile_s,
    }
    out = ROOT / "benchmarks" / "results" / "update_alternatives.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    lines = render(result)
    write_section("update-alternatives", lines, "Faster updates that were measured and not used")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
