"""Registration with Ray Tune's registry, so plain RLlib scripts can name our pieces."""

from __future__ import annotations


def register() -> dict[str, list[str]]:
    """Registers the Tune trainable ``"DAMADDPG"`` and every env name (idempotent; also run on
    ``import rllib_damarl``). Afterwards ``tune.Tuner("DAMADDPG", param_space=config)`` and
    ``config.environment("damarl/mpe_spread")`` work in any script that imported the package."""
    from ray.tune.registry import register_trainable

    from rllib_damarl.algorithms.dama_ddpg import DAMADDPG
    from rllib_damarl.envs import register_envs

    register_trainable("DAMADDPG", DAMADDPG)
    return {"trainables": ["DAMADDPG"], "envs": register_envs()}
