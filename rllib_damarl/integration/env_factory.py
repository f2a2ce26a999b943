"""Env names and envs: the names this package registers with Ray Tune's registry (the one place that
knows them, with their creators), and building any env the way RLlib does, from a registered name, a
gymnasium id, a class or a creator callable."""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
from ray.rllib.env.env_context import EnvContext
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.tune.registry import ENV_CREATOR, _global_registry, register_env

from rllib_damarl.delays.config import first_choice
from rllib_damarl.delays.single_agent import DelayedSingleAgentEnv, SingleAgentAsMultiAgent
from rllib_damarl.delays.world import DelayedMultiAgentEnv
from rllib_damarl.envs import MPE_ENVS, StopOnTargetEnv
from rllib_damarl.envs.mpe import make_creator
from rllib_damarl.integration.env_config import DELAYED_ENV, DELAYED_SINGLE_ENV, DelayedEnvConfig

INTERSECTION = "damarl/intersection"
STOP_ON_TARGET = "damarl/stop_on_target"


def make_intersection(env_config=None):
    """The creator of ``damarl/intersection`` (imports highway-env only now)."""
    from rllib_damarl.envs.intersection import IntersectionEnv  # highway-env, pygame: ~3 s, on first use

    return IntersectionEnv(env_config)


def make_delayed_env(env_config: Mapping[str, Any]) -> DelayedMultiAgentEnv:
    """The creator behind ``"damarl/delayed"`` (what :func:`~rllib_damarl.with_delays` configures);
    ``env_config`` is laid out as :class:`~rllib_damarl.integration.env_config.DelayedEnvConfig` says."""
    spec = DelayedEnvConfig.from_env_config(env_config)
    return DelayedMultiAgentEnv(
        make_env(spec.env, spec.env_config, env_config),
        **spec.delays.to_dict(),
        policy_of=spec.policy_of,
        aware=spec.aware,
        observe_delay=spec.observe_delay,
    )


def make_delayed_single_env(env_config: Mapping[str, Any]) -> DelayedSingleAgentEnv:
    """The creator behind ``"damarl/delayed_single"`` (``env_config`` as for ``"damarl/delayed"``)."""
    return DelayedSingleAgentEnv(make_delayed_env(env_config))


def register_envs() -> list[str]:
    """Registers every env name with Ray Tune's registry (idempotent); returns the names."""
    for name, scenario in MPE_ENVS.items():
        register_env(name, make_creator(scenario))
    register_env(STOP_ON_TARGET, StopOnTargetEnv)
    register_env(INTERSECTION, make_intersection)
    register_env(DELAYED_ENV, make_delayed_env)
    register_env(DELAYED_SINGLE_ENV, make_delayed_single_env)
    return env_names()


def env_names() -> list[str]:
    """Every env name :func:`register_envs` registers."""
    return [*MPE_ENVS, STOP_ON_TARGET, INTERSECTION, DELAYED_ENV, DELAYED_SINGLE_ENV]


def ensure_envs_registered() -> None:
    """Registers our env names again if Tune's registry lost them (``ray.shutdown()`` empties it)."""
    if not all(_global_registry.contains(ENV_CREATOR, name) for name in env_names()):
        register_envs()


def registered_env_names() -> list[str]:
    """Every env name in Tune's registry now (ours and the user's ``register_env`` names), sorted."""
    ensure_envs_registered()
    pending = {key for category, key in _global_registry._to_flush if category == ENV_CREATOR}
    flushed = {key for category, key in _global_registry._registered if category == ENV_CREATOR}
    return sorted(pending | flushed)


def make_env(env: Any, env_config: Mapping[str, Any] | None = None, parent: Any = None) -> MultiAgentEnv:
    """Creates the multi-agent env described by ``env`` (as in ``config.environment(env=...)``): a
    registered name, a gymnasium id, a class or a creator; a single-agent (gymnasium) env comes back
    as a one-agent :class:`~rllib_damarl.delays.single_agent.SingleAgentAsMultiAgent`.

    ``parent`` is the EnvContext RLlib handed to us, if any: its worker and vector indices are kept
    so that per-worker seeding in the wrapped env's creator still works.
    """
    cfg = dict(env_config or {})
    if isinstance(parent, EnvContext):
        ctx = parent.copy_with_overrides(env_config=cfg)
    else:
        ctx = EnvContext(cfg, worker_index=0)
    if isinstance(env, str):
        env = resolve_env_name(env)
        if _global_registry.contains(ENV_CREATOR, env):
            instance = _global_registry.get(ENV_CREATOR, env)(ctx)
        else:
            instance = gym.make(env, **cfg)
    elif callable(env):
        instance = env(ctx)
    else:
        raise ValueError(f"cannot build an env from {env!r}: give a registered name, a class or a creator")
    if isinstance(instance, MultiAgentEnv):
        return instance
    if isinstance(instance, gym.Env):  # a single-agent env: a one-agent game
        return SingleAgentAsMultiAgent(instance)
    raise ValueError(
        f"env {env!r} built a {type(instance).__name__}, neither a ray.rllib.env.MultiAgentEnv nor a gymnasium.Env"
    )


def _probe(env: Any, env_config: dict) -> tuple:
    env = make_env(env, env_config)
    try:
        return tuple((aid, env.get_action_space(aid)) for aid in sorted(env.possible_agents or env.agents, key=str))
    finally:
        env.close()


@functools.lru_cache(maxsize=64)
def _probe_cached(env_key: str) -> tuple:
    return _probe(*json.loads(env_key))


def game_agents(env: Any, env_config: Mapping[str, Any] | None = None) -> tuple:
    """(agent id, its action space) for every agent of the env, in game order (sorted by ``str``).

    Builds the env once per env + ``env_config`` (cached when both are JSON); a Tune search space in
    ``env_config`` is read at its first choice (the agents must not depend on it)."""
    env_config = first_choice(dict(env_config or {}))
    try:
        return _probe_cached(json.dumps([env, env_config], sort_keys=True))
    except TypeError:  # an env class, or a config that is not JSON: probe without the cache
        return _probe(env, env_config)


def resolve_env_name(env: str) -> str:
    """``env`` as a name Tune's registry or gymnasium builds: a registered name (``damarl/...``, re-registered
    if ``ray.shutdown()`` emptied the registry, or the user's ``register_env``), ``module:Class``
    (registered under that name by :func:`register_import`), or a gymnasium id. Raises ValueError
    naming the registered envs otherwise."""
    if env.startswith("damarl/") and not _global_registry.contains(ENV_CREATOR, env):
        ensure_envs_registered()  # ray.shutdown() empties Tune's registry
    if ":" in env:
        return register_import(env)
    if _global_registry.contains(ENV_CREATOR, env) or is_gymnasium_id(env):
        return env
    names = [n for n in registered_env_names() if n not in (DELAYED_ENV, DELAYED_SINGLE_ENV)]  # not wrappers
    raise ValueError(
        f"unknown env {env!r}: give a registered env name ({', '.join(names)}), a gymnasium id, "
        "or module:Class (a MultiAgentEnv class or env creator); or register it with "
        "ray.tune.registry.register_env"
    )


def register_import(name: str) -> str:
    """Registers ``module:Class`` (a MultiAgentEnv class or an env creator) with Tune's env registry
    under that very name, importing the module as ``python -m`` would (the current directory on the
    path); idempotent. The env then travels as a name: in trial names, configs and checkpoints.
    Raises ValueError in one line for a module that cannot be imported or fails while it is (whatever
    it raised), or a name it does not hold."""
    import importlib

    if _global_registry.contains(ENV_CREATOR, name):
        return name
    module_name, _, attr = name.partition(":")
    if not module_name or not attr:
        raise ValueError(f"env {name!r}: expected module:Class")
    try:
        target = importlib.import_module(module_name)
    except ImportError as e:
        raise ValueError(f"env {name!r}: cannot import {module_name!r} ({e})") from None
    except (Exception, SystemExit) as e:  # noqa: BLE001 - the user's module failed while it ran: say how
        detail = (str(e).strip().splitlines() or [""])[0]
        raise ValueError(
            f"env {name!r}: importing {module_name!r} raised {type(e).__name__}" + (f": {detail}" if detail else "")
        ) from None
    for part in attr.split("."):
        if not hasattr(target, part):
            raise ValueError(f"env {name!r}: {module_name!r} has no {attr!r}")
        target = getattr(target, part)
    if not callable(target):
        raise ValueError(f"env {name!r} is not a class or env creator")
    register_env(name, target)
    return name


def is_gymnasium_id(name: str) -> bool:
    try:
        gym.spec(name)
    except gym.error.Error:
        return False
    return True
