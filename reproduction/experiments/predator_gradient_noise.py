"""Why the centralized predators of Fig. 4c learn slower, measured early in training: how noisy
each variant's actor gradient is, and how well its critic fits, with a centralized critic (DAMA, MA)
and with a decentralized one (DA, DDPG).

For each variant and seed, the campaign's fig4 trial ``predator-prey-<variant>-s<seed>`` (the paper
preset, predators against the frozen DDPG prey) trains, and at each of ``--at`` env steps two things
are measured without changing the training (the replay buffer's sampling generator is put back, the
evaluation env runner's episodes and metrics too, nothing is updated), so the run trains as the
campaign trial does:

* the actor gradient: on ``--batches`` minibatches of 1024 from the run's own replay, the gradient of
  the predators' actor loss with respect to the actor's weights as training takes it (the learner's
  own losses): its signal-to-noise ratio ``SNR = |mean g|^2 / mean |g_b - mean g|^2`` (one minibatch's
  signal over its noise; the lower, the more updates an actor needs for the same progress), the mean
  cosine between two minibatches' gradients, its mean norm;
* the critic's fit: the predators' TD errors ``Q(z) - y`` with the learner's own target
  ``y = r + gamma * (1 - term) * Q'(z')`` on ``--batches`` replay minibatches (data it trains on) and on
  held-out data (100 fresh greedy episodes from the evaluation seeds, never in the replay), each as the
  fraction of the targets' variance left unexplained, ``mean (Q - y)^2 / var y``;

and the greedy touches per episode of the run's last evaluation. Writes one JSON (resumable:
finished runs are kept).

    .venv/bin/python -m reproduction.experiments.predator_gradient_noise [--at 65000 130000 195000] [--seeds 0 1 2] \\
        [--out docs/data/predator_gradient_noise.json]
"""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[2]  # the checkout
VARIANTS = ("DAMA", "MA", "DA", "DDPG")
MEASURED = {"snr", "heldout_unexplained"}  # a run recorded before a measure existed is run again


def gradient_stats(grads: np.ndarray) -> dict[str, float]:
    """SNR and mean pairwise cosine of minibatch gradients ``grads`` (batches, parameters)."""
    mean = grads.mean(0)
    noise = float(((grads - mean) ** 2).sum(1).mean())
    if noise == 0.0:
        raise ValueError("identical minibatch gradients: their noise is zero (draw more than one batch)")
    unit = grads / np.linalg.norm(grads, axis=1, keepdims=True)
    cos = unit @ unit.T
    n = len(grads)
    return {
        "snr": float((mean**2).sum()) / noise,
        "mean_cosine": float((cos.sum() - n) / (n * (n - 1))),
        "grad_norm": float(np.linalg.norm(grads, axis=1).mean()),
    }


def actor_gradients(algo, policy: str, batches: int, batch_size: int = 1024) -> np.ndarray:
    """(batches, actor parameters): the policy's actor-loss gradient on fresh replay minibatches."""
    import torch

    learner = algo.learner_group._learner
    modules = {pid: m.unwrapped() for pid, m in learner.module._rl_modules.items()}
    params = list(modules[policy].actor.parameters())
    out = []
    learner._log_losses = False
    for _ in range(batches):
        tensors = _tensors(algo.replay_buffer.sample_columns(batch_size))
        fwd = {pid: modules[pid]._forward_train(b) for pid, b in tensors.items()}
        learner.compute_losses(fwd_out=fwd, batch=tensors)
        grads = torch.autograd.grad(learner._losses[(policy, "actor")], params)
        learner._losses.clear()
        out.append(torch.cat([g.reshape(-1) for g in grads]).numpy())
    learner._log_losses = True
    return np.stack(out)


def _tensors(columns: dict) -> dict:
    import torch

    return {pid: {col: torch.from_numpy(np.asarray(v)) for col, v in cols.items()} for pid, cols in columns.items()}


def td_errors(algo, policy: str, columns: dict) -> tuple[np.ndarray, np.ndarray]:
    """The policy's critic values ``Q`` and TD targets ``y`` on a joint batch ``columns``, each
    ``(agents of the policy, critics, B)``, as the learner's critic loss takes them (captured from its
    ``mse_loss`` call, so the targets are the learner's own)."""
    import torch
    import torch.nn.functional as F

    learner = algo.learner_group._learner
    modules = {pid: m.unwrapped() for pid, m in learner.module._rl_modules.items()}
    tensors = _tensors(columns)
    trained = [pid for pid in tensors if learner.should_module_be_updated(pid)]
    captured, mse = [], F.mse_loss

    def capture(q, y, *args, **kwargs):
        captured.append((q.detach().numpy().copy(), y.detach().numpy().copy()))
        return mse(q, y, *args, **kwargs)

    learner._log_losses = False
    with torch.no_grad(), mock.patch.object(F, "mse_loss", capture):
        learner.compute_losses(
            fwd_out={pid: modules[pid]._forward_train(b) for pid, b in tensors.items()}, batch=tensors
        )
    learner._losses.clear()
    learner._log_losses = True
    if len(captured) != len(trained):
        raise RuntimeError(f"expected one critic loss per trained policy ({trained}), captured {len(captured)}")
    return captured[trained.index(policy)]


def unexplained(q: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """The TD errors' mean square, the targets' variance, and their ratio (the fraction of the
    targets' variance the critic leaves unexplained: 0 is a perfect fit, 1 no better than a constant)."""
    mse, var = float(((q - y) ** 2).mean()), float(y.var())
    if var == 0.0:
        raise ValueError("constant TD targets: the fit's fraction unexplained is undefined")
    return {"td_mse": mse, "target_var": var, "unexplained": mse / var}


def heldout_episodes(algo, episodes: int = 100) -> dict:
    """Joint columns of ``episodes`` fresh greedy episodes from the evaluation env runner (its seeds,
    the current weights), leaving its envs and metrics as they were."""
    # Imported on use, as in run(): this module's measures (gradient_stats, unexplained) need numpy only.
    from rllib_damarl.algorithms.dama_ddpg.joint_replay_buffer import JointReplayBuffer

    algo.eval_env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group, inference_only=True)
    runner = algo.eval_env_runner
    saved = runner.get_sampling_state()
    held = JointReplayBuffer(
        episodes * 1000, algo.replay_buffer.agents_of_policy
    )  # room for episodes of up to 1000 steps
    held.add(runner.sample(num_episodes=episodes, explore=False))
    runner.get_metrics()  # drop these episodes' metrics: the next evaluation reports its own only
    runner.set_sampling_state(saved)
    return {pid: {col: arr[: held.size] for col, arr in cols.items()} for pid, cols in held.data.items()}


def critic_fit(algo, policy: str, batches: int, batch_size: int = 1024) -> dict[str, float]:
    """The critic's fraction unexplained on ``batches`` replay minibatches (``train_*``) and on
    held-out greedy episodes (``heldout_*``)."""
    fits = [td_errors(algo, policy, algo.replay_buffer.sample_columns(batch_size)) for _ in range(batches)]
    train = unexplained(np.concatenate([q for q, _ in fits], -1), np.concatenate([y for _, y in fits], -1))
    heldout = unexplained(*td_errors(algo, policy, heldout_episodes(algo)))
    return {**{f"train_{k}": v for k, v in train.items()}, **{f"heldout_{k}": v for k, v in heldout.items()}}


@contextmanager
def replay_sampling_kept(algo):
    """Puts the replay buffer's sampling generator back: what is measured inside leaves training as is."""
    rng = algo.replay_buffer.rng.bit_generator.state
    try:
        yield
    finally:
        algo.replay_buffer.rng.bit_generator.state = rng


def run(variant: str, seed: int, at: list[int], batches: int) -> dict:
    # Imported here: reproduction.records and rllib_damarl load Ray, RLlib and torch (seconds), which this
    # module's measures (gradient_stats, unexplained) do not need, and `reproduction` is importable only
    # when the script runs as `python -m reproduction.experiments.predator_gradient_noise`.
    import ray
    import torch

    from reproduction.records import experiment_of
    from reproduction.trials import trials
    from rllib_damarl.integration.local_ray import start_local_ray
    from rllib_damarl.tune import experiment_file as ef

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
            with replay_sampling_kept(algo):
                points.append(
                    {
                        "env_steps": int(steps),
                        "eval_touches_per_episode": touches,
                        **gradient_stats(actor_gradients(algo, "predator", batches)),
                        **critic_fit(algo, "predator", batches),
                    }
                )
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
            if any(
                r["variant"] == variant
                and r["seed"] == seed
                and r["at"] == sorted(args.at)
                and all(MEASURED <= set(point) for point in r["points"])
                for r in rows
            ):
                continue  # resumable: a finished run (with every measure) is kept
            row = run(variant, seed, args.at, args.batches)
            print(json.dumps(row), flush=True)
            rows = [r for r in rows if (r["variant"], r["seed"]) != (variant, seed)] + [row]
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"batches": args.batches, "runs": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
