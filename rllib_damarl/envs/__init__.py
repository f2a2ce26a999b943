"""Envs registered for RLlib under stable names."""

from __future__ import annotations

from ray.tune.registry import register_env

from rllib_damarl.envs.mpe import SCENARIOS, MPEEnv, make_creator
from rllib_damarl.envs.intersection import IntersectionEnv
from rllib_damarl.envs.stop_on_target import StopOnTargetEnv

MPE_ENVS = {f"damarl/mpe_{name}": name for name in SCENARIOS}


def register_envs() -> list[str]:
    """Registers every env name with Ray Tune's registry (idempotent); returns the names."""
    from rllib_damarl.delayed_env import DelayedMultiAgentEnv
    from rllib_damarl.with_delays import DELAYED_ENV

    for name, scenario in MPE_ENVS.items():
        register_env(name, make_creator(scenario))
    register_env("damarl/stop_on_target", StopOnTargetEnv)
    register_env("damarl/intersection", IntersectionEnv)
    register_env(DELAYED_ENV, DelayedMultiAgentEnv.from_env_config)
    return [*MPE_ENVS, "damarl/stop_on_target", "damarl/intersection", DELAYED_ENV]


__all__ = ["IntersectionEnv", "MPEEnv", "MPE_ENVS", "StopOnTargetEnv", "register_envs"]
