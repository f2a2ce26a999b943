"""Greedy episodes from checkpoints: evaluation (optionally under another delay) and cross-play.

A checkpoint written by ``Algorithm.save_to_path`` (or by Tune) holds the config and the learner's
RLModules; episodes are played here, in-process, with each policy's greedy action
(``forward_inference``) on the delay-augmented observation exactly as PendingActions builds it.

Under a delay different from training, a delay-aware policy still gets the number of pending actions
it was trained with: the newest ones if the world now holds more, padded at the front with the
initial action if it holds fewer (with ``observe_delay``, their delays likewise: the newest ones, or
0 for the padding, divided by the trained maximum delay, so a longer test delay reads above 1).
That is the mismatch (robustness) evaluation.
"""

from __future__ import annotations

import pickle
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.utils.spaces.space_utils import clip_action, unsquash_action

from rllib_damarl.algorithms.dama_ddpg import DAMADDPG
from rllib_damarl.algorithms.dama_ppo import DAMAPPO
from rllib_damarl.delays.config import DelayConfig, DelaySpec, resolve_spec
from rllib_damarl.delays.keys import PENDING_ACTIONS, PENDING_DELAYS
from rllib_damarl.delays.pending_actions import augmentation_for
from rllib_damarl.delays.world import DelayedMultiAgentEnv, find_env
from rllib_damarl.integration.env_config import DelayedEnvConfig
from rllib_damarl.integration.env_factory import make_env
from rllib_damarl.integration.policy_loading import CheckpointError, find_checkpoint
from rllib_damarl.integration.with_delays import policy_id_of


class WorldError(ValueError):
    """A checkpoint's world that cannot be built as asked (bad test delays, no rendering)."""


@dataclass
class Trained:
    """What a checkpoint holds: the algorithm config and the learner's RLModules."""

    config: Any
    modules: Any
    path: Path

    def policy_of(self, agent_id) -> str:
        return policy_id_of(self.config, agent_id)

    def delay_spec(self, world: DelayedMultiAgentEnv) -> DelaySpec:
        """The delays, awareness and ``observe_delay`` this run trained with, resolved for the agents
        of ``world`` (whose delays may differ: a test delay); no delays if it trained without."""
        agents = list(world.possible_agents)
        policy_of = {a: self.policy_of(a) for a in agents}
        spec = DelayedEnvConfig.of(self.config)
        delays = DelayConfig() if spec is None else spec.delays.with_dt(world.dt)
        return resolve_spec(
            delays.resolve(agents, world.action_spaces, policy_of),
            True if spec is None else spec.aware,
            False if spec is None else spec.observe_delay,
            agents,
            policy_of,
        )


def checkpoint_labels(checkpoints: list[str | Path | Trained]) -> list[str]:
    """Short names that tell the checkpoints apart (paths, or loaded runs): the last part of each path,
    or for Tune's ``checkpoint_NNNNNN`` its trial directory's name; where two names are equal, more of
    their paths (``trial/checkpoint_000003``, ``experiment/trial``). The same checkpoint twice keeps
    one name."""
    paths = [Path(c.path if isinstance(c, Trained) else c).resolve() for c in checkpoints]

    def names(path: Path) -> list[str]:  # longer and longer, the trial's name first
        parts = path.parts[1:] or (str(path),)
        out = ["/".join(parts[-k:]) for k in range(1, len(parts) + 1)]
        return [parts[-2], *out[1:]] if len(out) > 1 and re.fullmatch(r"checkpoint_\d+", parts[-1]) else out

    options = [names(p) for p in paths]
    chosen = [0] * len(paths)
    while True:
        labels = [o[min(i, len(o) - 1)] for o, i in zip(options, chosen)]
        clash = [
            k
            for k, label in enumerate(labels)
            if any(label == other and paths[k] != paths[j] for j, other in enumerate(labels) if j != k)
        ]
        if not clash or all(chosen[k] >= len(options[k]) - 1 for k in clash):
            return labels
        for k in clash:
            chosen[k] += 1


def load(path: str | Path) -> Trained:
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModule

    ckpt = find_checkpoint(path)
    try:
        with open(ckpt / "class_and_ctor_args.pkl", "rb") as f:
            saved = pickle.load(f)
    except ModuleNotFoundError as e:  # e.g. the user's own env class
        raise CheckpointError(
            f"{ckpt}: its config needs the module {e.name!r}, which cannot be imported here; run "
            "from the directory that holds it, or put it on PYTHONPATH"
        ) from None
    algo_cls = saved["class"]
    if not issubclass(algo_cls, (DAMADDPG, DAMAPPO)):
        raise CheckpointError(
            f"{ckpt} is a {algo_cls.__name__} checkpoint; greedy evaluation here plays DAMA-DDPG and "
            "DAMA-PPO checkpoints only"
        )
    config = algo_cls.get_default_config().update_from_dict(saved["ctor_args_and_kwargs"][0][0])
    modules = MultiRLModule.from_checkpoint(str(ckpt / "learner_group" / "learner" / "rl_module"))
    return Trained(config=config, modules=modules, path=ckpt)


def make_world(trained: Trained, delay_overrides: Mapping[str, Any] | None = None, render: bool = False):
    """The checkpoint's env (with its delays, or ``delay_overrides`` replacing them)."""
    cfg = trained.config
    spec = DelayedEnvConfig.of(cfg)
    if spec is not None:
        base_spec, base_cfg, delays, policy_of = spec.env, dict(spec.env_config), spec.delays.to_dict(), spec.policy_of
    else:
        base_spec, base_cfg, delays, policy_of = cfg.env, dict(cfg.env_config or {}), {}, None
    if render:
        base_cfg["render_mode"] = "rgb_array"
    if delay_overrides:
        for kind in ("action", "observation"):  # a new delay in steps replaces one in seconds, and vice versa
            if f"{kind}_delay" in delay_overrides or f"{kind}_delay_s" in delay_overrides:
                delays.pop(f"{kind}_delay", None)
                delays.pop(f"{kind}_delay_s", None)
        delays.update(delay_overrides)
    try:
        base = make_env(base_spec, base_cfg)
    except (ValueError, TypeError) as e:
        raise WorldError(
            f"cannot render {base_spec!r} ({e})" if render else f"cannot build {base_spec!r}: {e}"
        ) from None
    try:
        return DelayedMultiAgentEnv(base, **delays, policy_of=policy_of)
    except ValueError as e:
        base.close()
        raise WorldError(f"the delays {delay_overrides}: {e}" if delay_overrides else str(e)) from None


class GreedyAgents:
    """Acts for every agent with its policy's greedy action on its (augmented) observation."""

    def __init__(
        self,
        world: DelayedMultiAgentEnv,
        modules_of: Mapping[Any, Any],
        trained: Mapping[Any, DelaySpec],
        configs: Mapping[Any, Any] | None = None,
    ):
        """``trained``: per agent, the :class:`DelaySpec` its policy's run trained with (how many
        pending actions it sees, whether and by what its delays are divided), which the world's
        delays need not match; ``configs``: per agent, its run's algorithm config (how a
        distribution's actions map to the env's: ``normalize_actions``, ``clip_actions``)."""
        self.world = world
        self.modules_of = dict(modules_of)
        self.configs = dict(configs or {})
        self.aug = {}
        for aid in world.possible_agents:
            spec = trained[aid]
            aug = augmentation_for(
                world.observation_spaces[aid],
                world.action_spaces[aid],
                spec.augmented_length(aid),
                world.delays[aid].initial_action,
                aid,
                spec.delay_scale(aid),
            )
            trained_dim = int(np.prod(self.modules_of[aid].observation_space.shape))
            given = world.observation_spaces[aid] if aug is None else aug.space
            if int(np.prod(given.shape)) != trained_dim:
                raise ValueError(
                    f"agent {aid!r}: the policy expects {trained_dim} inputs, the world gives "
                    f"{int(np.prod(given.shape))} (its observation and {spec.augmented_length(aid)} pending actions"
                    + (" and their delays)" if spec.observes_delay(aid) else ")")
                )
            if aug is not None:
                self.aug[aid] = aug

    @classmethod
    def of(cls, trained: Trained, world: DelayedMultiAgentEnv) -> GreedyAgents:
        """Every agent of ``world`` played by its policy in one checkpoint, aware as trained."""
        return cls.of_runs({a: trained for a in world.possible_agents}, world)

    @classmethod
    def of_runs(cls, owner: Mapping[Any, Trained], world: DelayedMultiAgentEnv) -> GreedyAgents:
        """Each agent of ``world`` played by its policy in the run ``owner[agent]``, as trained."""
        specs = {id(run): run.delay_spec(world) for run in owner.values()}
        return cls(
            world,
            {a: run.modules[run.policy_of(a)] for a, run in owner.items()},
            {a: specs[id(run)] for a, run in owner.items()},
            {a: run.config for a, run in owner.items()},
        )

    def observe(self, aid, obs, info) -> np.ndarray:
        if aid not in self.aug:
            return np.asarray(obs, np.float32).reshape(-1)
        aug = self.aug[aid]
        if aug.length == 0:  # a non-Box observation, flattened only
            return aug.augment(obs, ())
        n, world_pending = aug.length, tuple(info[PENDING_ACTIONS])
        # The trained number of pending actions: the newest ones, or initial-padded at the front
        # (with delay 0: an initial action is at the actuator from the start).
        pad = n - len(world_pending)
        pending = world_pending[-n:] if pad <= 0 else (aug.initial,) * pad + world_pending
        delays = None
        if aug.delay_scale is not None:
            world_delays = tuple(info[PENDING_DELAYS])
            delays = world_delays[-n:] if pad <= 0 else (0,) * pad + world_delays
        return aug.augment(obs, pending, delays)

    def act(self, obs: Mapping, infos: Mapping) -> dict:
        actions = {}
        with torch.no_grad():
            for aid, o in obs.items():
                x = torch.as_tensor(self.observe(aid, o, infos[aid]))[None]
                a = self._greedy(aid, x)
                actions[aid] = a if isinstance(self.world.action_spaces[aid], gym.spaces.Box) else int(a)
        return actions

    def _greedy(self, aid, x: torch.Tensor) -> np.ndarray:
        """The policy's greedy action in the env's units: DAMA-DDPG's actor returns it; a stochastic
        policy's (DAMA-PPO's) is its distribution's deterministic action (the mode, or the mean),
        scaled from [-1, 1] to a Box's bounds and clipped as its run's env runners do."""
        module = self.modules_of[aid]
        out = module.forward_inference({Columns.OBS: x})
        if Columns.ACTIONS in out:
            return out[Columns.ACTIONS][0].numpy()
        dist = module.get_inference_action_dist_cls().from_logits(out[Columns.ACTION_DIST_INPUTS])
        a = dist.to_deterministic().sample()[0].numpy()
        space, config = self.world.action_spaces[aid], self.configs.get(aid)
        if isinstance(space, gym.spaces.Box) and config is not None:
            if config.normalize_actions:  # what RLlib's module-to-env connector does
                a = unsquash_action(a, space)
            elif config.clip_actions:
                a = clip_action(a, space)
        return np.asarray(a, np.float32) if isinstance(space, gym.spaces.Box) else a


def play(
    world: DelayedMultiAgentEnv, agents: GreedyAgents, episodes: int, seed: int = 0, frames: list | None = None
) -> list[dict]:
    """Greedy episodes; per episode the team return, each agent's return and the task metrics."""
    out = []
    for ep in range(episodes):
        obs, infos = world.reset(seed=seed + ep)
        returns = {aid: 0.0 for aid in world.possible_agents}
        if frames is not None and ep == 0:
            frames.append(world.render())
        acting = dict(obs)
        for _ in range(100_000):
            obs, rew, term, trunc, infos = world.step(agents.act(acting, infos))
            for aid, r in rew.items():
                returns[aid] = returns.get(aid, 0.0) + float(r)
            if frames is not None and ep == 0:
                frames.append(world.render())
            if term["__all__"] or trunc["__all__"]:
                break
            acting = {aid: o for aid, o in obs.items() if not (term.get(aid) or trunc.get(aid))}
        source = find_env(world, lambda e: hasattr(e, "episode_metrics"))
        metrics = source.episode_metrics() if source is not None else {}
        out.append({"team_return": sum(returns.values()), "agent_returns": returns, **metrics})
    return out


def summarize(episodes: list[dict]) -> dict:
    """Mean and std over the episodes of the team return, each task metric and each agent's return
    (``agent_returns``: agent id -> {mean, std})."""
    keys = [k for k in episodes[0] if k != "agent_returns"]
    summary: dict = {"episodes": len(episodes)}
    for k in keys:
        v = np.array([e[k] for e in episodes], float)
        summary[k] = {"mean": float(v.mean()), "std": float(v.std())}
    summary["agent_returns"] = {}
    for aid in episodes[0]["agent_returns"]:
        v = np.array([e["agent_returns"][aid] for e in episodes], float)
        summary["agent_returns"][str(aid)] = {"mean": float(v.mean()), "std": float(v.std())}
    return summary


def evaluate(
    checkpoint: str | Path,
    episodes: int = 100,
    delay_overrides: Mapping[str, Any] | None = None,
    seed: int = 0,
    render_to: str | Path | None = None,
) -> dict:
    """Greedy evaluation of a checkpoint; mean and std of the team return and task metrics."""
    trained = load(checkpoint)
    world = make_world(trained, delay_overrides, render=render_to is not None)
    agents = GreedyAgents.of(trained, world)
    frames: list | None = [] if render_to is not None else None
    result = summarize(play(world, agents, episodes, seed=seed, frames=frames))
    result["checkpoint"] = str(trained.path)
    result["delays"] = {
        str(a): {"action_steps": d.action_steps, "observation_steps": d.observation_steps}
        for a, d in world.delays.items()
    }
    if frames:
        from PIL import Image

        images = [Image.fromarray(f) for f in frames if f is not None]
        frame_ms = int(round(1000 * (world.dt or 0.1)))  # real time: one frame per env step
        images[0].save(render_to, save_all=True, append_images=images[1:], duration=frame_ms, loop=0)
        result["render"] = str(render_to)
    world.close()
    return result


def crossplay(
    checkpoints: list[str | Path], episodes: int = 50, seed: int = 0, predator_prefix: str = "adversary"
) -> dict:
    """Predators from checkpoint i against prey from checkpoint j (the paper's Table II), in the world
    (env and delays) of the predators' checkpoint. Returns the matrix of touches per episode.

    Raises:
        ValueError: for checkpoints of different tasks (envs, env settings or agents) or a task
            without predators and prey.
    """
    return crossplay_runs([load(c) for c in checkpoints], episodes, seed, predator_prefix)


def _task_of(run: Trained) -> tuple:
    spec = DelayedEnvConfig.of(run.config)
    env, env_config = (spec.env, dict(spec.env_config)) if spec is not None else (run.config.env, run.config.env_config)
    return str(env), repr(sorted((str(k), repr(v)) for k, v in (env_config or {}).items()))


def crossplay_runs(runs: list[Trained], episodes: int = 50, seed: int = 0, predator_prefix: str = "adversary") -> dict:
    """:func:`crossplay` of runs already loaded."""
    tasks = {_task_of(r) for r in runs}
    if len(tasks) > 1:
        raise ValueError(
            "crossplay needs checkpoints of one task (same env and env_config); got "
            + "; ".join(f"{r.path.name}: {_task_of(r)[0]} {_task_of(r)[1]}" for r in runs)
        )
    matrix = []
    for pred in runs:
        row = []
        for prey in runs:
            world = make_world(pred)
            is_pred = {a: str(a).startswith(predator_prefix) for a in world.possible_agents}
            if not any(is_pred.values()) or all(is_pred.values()):
                world.close()
                raise ValueError(
                    f"crossplay needs a task with predators (agents named {predator_prefix}*) and prey "
                    f"(predator-prey: damarl/mpe_tag); {_task_of(pred)[0]} has {world.possible_agents}"
                )
            agents = GreedyAgents.of_runs({a: pred if is_pred[a] else prey for a in world.possible_agents}, world)
            eps = play(world, agents, episodes, seed=seed)
            key = "touches_per_episode" if "touches_per_episode" in eps[0] else "team_return"
            v = np.array([e[key] for e in eps], float)
            row.append({"mean": float(v.mean()), "std": float(v.std()), "metric": key})
            world.close()
        matrix.append(row)
    return {"checkpoints": [str(r.path) for r in runs], "matrix": matrix}
