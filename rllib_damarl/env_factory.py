"""Building an env the way RLlib does: from a registered name, a class, or a creator callable."""

from __future__ import annotations

from typing import Any, Callable, Mapping

from ray.rllib.env.env_context import EnvContext
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.tune.registry import ENV_CREATOR, _global_registry


def make_env(env: Any, env_config: Mapping[str, Any] | None = None, parent: Any = None) -> MultiAgentEnv:
    """Creates the multi-agent env described by ``env`` (as in ``config.environment(env=...)``): a
    registered name, a gymnasium id, a class or a creator; a single-agent (gymnasium) env comes back
    as a one-agent :class:`~rllib_damarl.single_agent.SingleAgentAsMultiAgent`.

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
            import gymnasium as gym

            instance = gym.make(env, **cfg)
    elif callable(env):
        instance = env(ctx)
    else:
        raise ValueError(f"cannot build an env from {env!r}: give a registered name, a class or a creator")
    if isinstance(instance, MultiAgentEnv):
        return instance
    import gymnasium as gym

    if isinstance(instance, gym.Env):  # a single-agent env: a one-agent game
        from rllib_damarl.single_agent import SingleAgentAsMultiAgent

        return SingleAgentAsMultiAgent(instance)
    raise ValueError(f"env {env!r} built a {type(instance).__name__}, neither a ray.rllib.env.MultiAgentEnv nor a "
                     "gymnasium.Env")


def resolve_env_name(env: str) -> str:
    """``env`` as a name Tune's registry or gymnasium builds: a registered name (``damarl/...``, re-registered
    if ``ray.shutdown()`` emptied the registry, or the user's ``register_env``), ``module:Class``
    (registered under that name by :func:`register_import`), or a gymnasium id. Raises ValueError
    naming the registered envs otherwise."""
    if env.startswith("damarl/") and not _global_registry.contains(ENV_CREATOR, env):
        from rllib_damarl.registration import ensure_registered  # ray.shutdown() empties Tune's registry

        ensure_registered()
    if ":" in env:
        return register_import(env)
    if _global_registry.contains(ENV_CREATOR, env) or is_gymnasium_id(env):
        return env
    from rllib_damarl.delayed_env_config import DELAYED_ENV
    from rllib_damarl.registration import registered_env_names
    from rllib_damarl.single_agent import DELAYED_SINGLE_ENV

    names = [n for n in registered_env_names() if n not in (DELAYED_ENV, DELAYED_SINGLE_ENV)]  # not wrappers
    raise ValueError(f"unknown env {env!r}: give a registered env name ({', '.join(names)}), a gymnasium id, "
                     "or module:Class (a MultiAgentEnv class or env creator); or register it with "
                     "ray.tune.registry.register_env")


def register_import(name: str) -> str:
    """Registers ``module:Class`` (a MultiAgentEnv class or an env creator) with Tune's env registry
    under that very name, importing the module as ``python -m`` would (the current directory on the
    path); idempotent. The env then travels as a name: in trial names, configs and checkpoints."""
    import importlib

    from ray.tune.registry import register_env

    if _global_registry.contains(ENV_CREATOR, name):
        return name
    module_name, _, attr = name.partition(":")
    if not module_name or not attr:
        raise ValueError(f"env {name!r}: expected module:Class")
    try:
        target = importlib.import_module(module_name)
    except ImportError as e:
        raise ValueError(f"env {name!r}: cannot import {module_name!r} ({e})") from None
    for part in attr.split("."):
        if not hasattr(target, part):
            raise ValueError(f"env {name!r}: {module_name!r} has no {attr!r}")
        target = getattr(target, part)
    if not callable(target):
        raise ValueError(f"env {name!r} is not a class or env creator")
    register_env(name, target)
    return name


def is_gymnasium_id(name: str) -> bool:
    import gymnasium as gym

    try:
        gym.spec(name)
    except gym.error.Error:
        return False
    return True


def find_env(env: Any, predicate: Callable[[Any], bool]) -> Any | None:
    """The first env in the wrapper chain of ``env`` (a vector env's first sub-env, then each
    ``.env`` inward) for which ``predicate`` holds, or None."""
    for _ in range(32):
        if env is None:
            return None
        if predicate(env):
            return env
        if hasattr(env, "envs"):
            env = env.envs[0]
        elif hasattr(env, "env"):
            env = env.env
        else:
            return None
    return None
