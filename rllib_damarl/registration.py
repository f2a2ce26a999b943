"""Registration with Ray Tune's registry, so plain RLlib scripts can name our pieces: the one place
that knows every registered name."""

from __future__ import annotations

INTERSECTION = "damarl/intersection"
STOP_ON_TARGET = "damarl/stop_on_target"


def make_intersection(env_config=None):
    """The creator of ``damarl/intersection`` (imports highway-env only now)."""
    from rllib_damarl.envs.intersection import IntersectionEnv

    return IntersectionEnv(env_config)


def register_envs() -> list[str]:
    """Registers every env name with Ray Tune's registry (idempotent); returns the names."""
    from ray.tune.registry import register_env

    from rllib_damarl.delayed_env import DelayedMultiAgentEnv
    from rllib_damarl.delayed_env_config import DELAYED_ENV
    from rllib_damarl.envs import MPE_ENVS, StopOnTargetEnv
    from rllib_damarl.envs.mpe import make_creator
    from rllib_damarl.single_agent import DELAYED_SINGLE_ENV, DelayedSingleAgentEnv

    for name, scenario in MPE_ENVS.items():
        register_env(name, make_creator(scenario))
    register_env(STOP_ON_TARGET, StopOnTargetEnv)
    register_env(INTERSECTION, make_intersection)
    register_env(DELAYED_ENV, DelayedMultiAgentEnv.from_env_config)
    register_env(DELAYED_SINGLE_ENV, DelayedSingleAgentEnv.from_env_config)
    return env_names()


def register() -> dict[str, list[str]]:
    """Registers the Tune trainable ``"DAMADDPG"`` and every env name (idempotent; also run on
    ``import rllib_damarl``). Afterwards ``tune.Tuner("DAMADDPG", param_space=config)`` and
    ``config.environment("damarl/mpe_spread")`` work in any script that imported the package."""
    from ray.tune.registry import register_trainable

    from rllib_damarl.algorithms.dama_ddpg import DAMADDPG

    register_trainable("DAMADDPG", DAMADDPG)
    return {"trainables": ["DAMADDPG"], "envs": register_envs()}


def ensure_registered() -> None:
    """Registers again if Tune's registry lost our names (``ray.shutdown()`` empties it)."""
    from ray.tune.registry import ENV_CREATOR, TRAINABLE_CLASS, _global_registry

    if not (_global_registry.contains(TRAINABLE_CLASS, "DAMADDPG")
            and all(_global_registry.contains(ENV_CREATOR, name) for name in env_names())):
        register()


def env_names() -> list[str]:
    """Every env name :func:`register_envs` registers."""
    from rllib_damarl.delayed_env_config import DELAYED_ENV
    from rllib_damarl.envs import MPE_ENVS
    from rllib_damarl.single_agent import DELAYED_SINGLE_ENV

    return [*MPE_ENVS, STOP_ON_TARGET, INTERSECTION, DELAYED_ENV, DELAYED_SINGLE_ENV]


def registered_env_names() -> list[str]:
    """Every env name in Tune's registry now (ours and the user's ``register_env`` names), sorted."""
    from ray.tune.registry import ENV_CREATOR, _global_registry

    ensure_registered()
    pending = {key for category, key in _global_registry._to_flush if category == ENV_CREATOR}
    flushed = {key for category, key in _global_registry._registered if category == ENV_CREATOR}
    return sorted(pending | flushed)
