"""How much of an agent's pending actions the delay-unaware observation already tells.

A delay-unaware (MA) policy sees o_i only; the pending actions, which execute over the next k steps,
are hidden from it. On the greedy closed loop of a trained policy they are not arbitrary, though:
they were chosen from recent observations, by a deterministic actor, in a deterministic world. This
script plays greedy test episodes of each checkpoint, records (o_i, pending actions of i) at every
agent step, fits a regression from o_i to the pending actions on 70% of the episodes, one per policy
(agents with policies of their own act by different functions of what they see), and reports the
R^2 on the other 30% (per pending slot, oldest first, with the variances summed over the action's
components, and their mean; over all agents, and per policy): linear least squares and a small MLP.
R^2 near 1 means the delayed world is nearly Markov in o_i along these trajectories. The same fit of
o_i -> the greedy action i's policy chose there (``r2_greedy_action``) is the measure's ceiling: for
a delay-unaware policy that action is a known function of o_i, so a low value says the fit, not the
observation, is what falls short (too few episodes for the input's dimension). Any checkpoint of a
task with Box actions works (the intersection, cooperative navigation).
``--exploration-scale`` adds the training's Gaussian exploration noise (std as a fraction of half the
action range, clipped to the bounds) to every action, as in the replay data the critics learn from;
with several scales, one row per checkpoint and scale.

    .venv/bin/python reproduction/experiments/pending_predictability.py \
        results/intersection_learning/MA_0.8s_s0/step_151... results/intersection_learning/DAMA_0.8s_s0/step_...
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np


class Steps(NamedTuple):
    """One row per agent step: what i observed, its pending actions (flattened, oldest first), the
    greedy action its policy chose there (before any exploration noise), the episode and i's policy."""

    obs: np.ndarray
    pending: np.ndarray
    greedy: np.ndarray
    episode: np.ndarray
    policy: np.ndarray
    action_size: int


def collect(checkpoint: str, episodes: int, seed: int, exploration_scale: float = 0.0) -> Steps:
    """Every agent step of greedy (or, with ``exploration_scale``, noisy) episodes of a checkpoint."""
    # Imported here: rllib_damarl loads Ray, RLlib and torch (seconds), and the fits below need numpy only.
    from rllib_damarl.analysis.evaluation import GreedyAgents, load, make_world
    from rllib_damarl.delays.keys import PENDING_ACTIONS

    trained = load(checkpoint)
    world = make_world(trained)
    agents = GreedyAgents.of(trained, world)
    rng = np.random.default_rng(seed)
    rows: dict[str, list] = {"obs": [], "pending": [], "greedy": [], "episode": [], "policy": []}

    def noisy(actions):
        out = {}
        for aid, a in actions.items():
            space = world.action_spaces[aid]
            noise = exploration_scale * 0.5 * (space.high - space.low) * rng.standard_normal(space.shape)
            out[aid] = np.clip(a + noise, space.low, space.high).astype(space.dtype)
        return out

    for ep in range(episodes):
        obs, infos = world.reset(seed=seed + ep)
        while True:
            actions = agents.act(obs, infos)
            for aid, o in obs.items():
                rows["obs"].append(np.asarray(o, np.float32).reshape(-1))
                rows["pending"].append(np.asarray(infos[aid][PENDING_ACTIONS], np.float32).reshape(-1))
                rows["greedy"].append(np.asarray(actions[aid], np.float32).reshape(-1))
                rows["episode"].append(ep)
                rows["policy"].append(trained.policy_of(aid))
            obs, _, term, trunc, infos = world.step(noisy(actions))
            if term["__all__"] or trunc["__all__"]:
                break
            obs = {aid: o for aid, o in obs.items() if not (term.get(aid) or trunc.get(aid))}
    world.close()
    action_size = int(np.prod(next(iter(world.action_spaces.values())).shape))
    return Steps(
        *(
            np.stack(rows[k]) if k in ("obs", "pending", "greedy") else np.asarray(rows[k])
            for k in ("obs", "pending", "greedy", "episode", "policy")
        ),
        action_size,
    )


def r2(y: np.ndarray, pred: np.ndarray, groups: int) -> np.ndarray:
    """R^2 (1 - residual variance / variance) of each of ``groups`` equal column groups of (N, C), the
    variances summed over a group's columns (so a constant component adds nothing)."""
    residual = ((y - pred) ** 2).mean(0).reshape(groups, -1).sum(1)
    variance = y.var(0).reshape(groups, -1).sum(1)
    return 1.0 - residual / np.maximum(variance, 1e-12)


def held_out_r2(
    x: np.ndarray, y: np.ndarray, slots: int, train: np.ndarray, policy: np.ndarray, fit: Callable
) -> tuple[np.ndarray, dict[str, float]]:
    """R^2 per slot on the held-out rows of one regression x -> y per policy (fitted on the ``train``
    rows), over all agents, and its mean per policy."""
    pred, by_policy = np.zeros_like(y[~train]), {}
    for pid in np.unique(policy):
        fitted, tested = train & (policy == pid), (policy == pid)[~train]
        pred[tested] = fit(x[fitted], y[fitted], x[~train][tested])
        by_policy[str(pid)] = round(float(r2(y[~train][tested], pred[tested], slots).mean()), 3)
    return r2(y[~train], pred, slots), by_policy


def fit_linear(x, y, x_test):
    a = np.hstack([x, np.ones((len(x), 1))])
    w, *_ = np.linalg.lstsq(a, y, rcond=None)
    return np.hstack([x_test, np.ones((len(x_test), 1))]) @ w


def fit_mlp(x, y, x_test, steps: int = 3000, seed: int = 0):
    import torch

    torch.manual_seed(seed)
    mean, std = x.mean(0), x.std(0) + 1e-6
    xt, yt = torch.as_tensor((x - mean) / std), torch.as_tensor(y)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, y.shape[1]),
    )
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    for _ in range(steps):
        idx = torch.randint(len(xt), (256,))
        loss = ((net(xt[idx]) - yt[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        return net(torch.as_tensor((x_test - mean) / std)).numpy()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--exploration-scale", type=float, nargs="+", default=[0.0])
    p.add_argument("--out", default=None, help="write the results to this JSON file")
    args = p.parse_args()

    import torch

    torch.set_num_threads(1)
    results = []
    for ckpt in args.checkpoints:
        for scale in args.exploration_scale:
            steps = collect(ckpt, args.episodes, args.seed, scale)
            train = steps.episode < int(0.7 * args.episodes)
            slots = steps.pending.shape[1] // steps.action_size
            row = {
                "checkpoint": ckpt,
                "exploration_scale": scale,
                "agent_steps": len(steps.obs),
                "pending_slots": slots,
                "action_size": steps.action_size,
            }
            for name, fit in (("linear", fit_linear), ("mlp", fit_mlp)):
                per_slot, by_policy = held_out_r2(steps.obs, steps.pending, slots, train, steps.policy, fit)
                ceiling, _ = held_out_r2(steps.obs, steps.greedy, 1, train, steps.policy, fit)
                row[name] = {
                    "r2_per_slot_oldest_first": [round(float(v), 3) for v in per_slot],
                    "r2_mean": round(float(per_slot.mean()), 3),
                    "r2_mean_per_policy": by_policy,
                    "r2_greedy_action": round(float(ceiling[0]), 3),
                }
            results.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
