"""How noisy each Fig. 4c variant's actor gradient is: the predators' minibatch policy gradient,
early in training, with a centralized critic (DAMA, MA) and with a decentralized one (DA, DDPG).

For each variant and seed, the campaign's fig4 trial ``predator-prey-<variant>-s<seed>`` (the paper
preset, predators against the frozen DDPG prey) trains, and at each of ``--at`` env steps, on
``--batches`` minibatches of 1024 from its own replay buffer, the gradient of the predators' actor
loss with respect to the actor's weights is taken as training takes it (the learner's own losses;
nothing is updated). Reported per run and point: the gradient's signal-to-noise ratio
``SNR = |mean g|^2 / mean |g_b - mean g|^2`` (one minibatch's signal over its noise; the lower, the
more updates an actor needs for the same progress), the mean cosine between two minibatches'
gradients, its mean norm, and the greedy touches per episode of the run's last evaluation. Writes
one JSON (resumable: finished runs are kept).

    .venv/bin/python experiments/predator_gradient_noise.py [--at 65000 130000 195000] [--seeds 0 1 2] \\
        [--out docs/data/predator_gradient_noise.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("DAMA", "MA", "DA", "DDPG")


def gradient_stats(grads: np.ndarray) -> dict[str, float]:
    """SNR and mean pairwise cosine of minibatch gradients ``grads`` (batches, parameters)."""
    mean = grads.mean(0)
    noise = float(((grads - mean) ** 2).sum(1).mean())
    if noise == 0.0:
        raise ValueError("identical minibatch gradients: their noise is zero (draw more than one batch)")
    unit = grads / np.linalg.norm(grads, axis=1, keepdims=True)
    cos = unit @ unit.T
    n = len(grads)
    return {"snr": float((mean ** 2).sum()) / noise, "mean_cosine": float((cos.sum() - n) / (n * (n - 1))),
            "grad_norm": float(np.linalg.norm(grads, axis=1).mean())}


def actor_gradients(algo, policy: str, batches: int, batch_size: int = 1024) -> np.ndarray:
    """(batches, actor parameters): the policy's actor-loss gradient on fresh replay minibatches."""
    import torch

    learner = algo.learner_group._learner
    modules = {pid: m.unwrapped() for pid, m in learner.module._rl_modules.items()}
    params = list(modules[policy].actor.parameters())
    out = []
    learner._log_losses = False
    for _ in range(batches):
        sample = algo.replay_buffer.sample_columns(batch_size)
        tensors = {pid: {col: torch.from_numpy(np.asarray(v)) for col, v in cols.items()} for pid, cols in sample.items()}
        fwd = {pid: modules[pid]._forward_train(b) for pid, b in tensors.items()}
        learner.compute_losses(fwd_out=fwd, batch=tensors)
        grads = torch.autograd.grad(learner._losses[(policy, "actor")], params)
        learner._losses.clear()
        out.append(torch.cat([g.reshape(-1) for g in grads]).numpy())
    learner._log_losses = True
    return np.stack(out)


def run(variant: str, seed: int, at: list[int], batches: int) -> dict:
    import ray
    import torch

    from rllib_damarl import experiment_file as ef
    from rllib_damarl.campaign.runner import experiment_of
    from rllib_damarl.campaign.trials import trials
    from rllib_damarl.local_ray import start_local_ray

    torch.set_num_threads(1)
    trial = next(t for t in trials("fig4") if t.name == f"predator-prey-{variant}-s{seed}")
    config = ef.build_config(trial.experiment, experiment_of(trial, ROOT))
    start_local_ray(1, log_to_driver=False)
    t0, points, touches = time.time(), [], None
    try:
        algo = config.build_algo()
        for target in sorted(at):
            while True:
                result = algo.train()
                steps = result["env_runners"]["num_env_steps_sampled_lifetime"]
                evaluated = result.get("evaluation", {}).get("env_runners", {})
                touches = float(evaluated["touches_per_episode"]) if "touches_per_episode" in evaluated else touches
                if steps >= target:
                    break
            points.append({"env_steps": int(steps), "eval_touches_per_episode": touches,
                           **gradient_stats(actor_gradients(algo, "predator", batches))})
        algo.stop()
    finally:
        ray.shutdown()
    return {"variant": variant, "seed": seed, "at": sorted(at), "points": points, "wall_s": round(time.time() - t0, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--at", type=int, nargs="+", default=[65_000, 130_000, 195_000])
    parser.add_argument("--batches", type=int, default=64)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "data" / "predator_gradient_noise.json")
    args = parser.parse_args()
    rows = json.loads(args.out.read_text())["runs"] if args.out.exists() else []
    for seed in args.seeds:
        for variant in args.variants:
            if any(r["variant"] == variant and r["seed"] == seed and r["at"] == sorted(args.at) for r in rows):
                continue  # resumable: a finished run is kept
            row = run(variant, seed, args.at, args.batches)
            print(json.dumps(row), flush=True)
            rows = [r for r in rows if (r["variant"], r["seed"]) != (variant, seed)] + [row]
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"batches": args.batches, "runs": rows},
                                           indent=1) + "\n")


if __name__ == "__main__":
    main()
