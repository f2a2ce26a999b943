"""Registration with Ray Tune's registry, so plain RLlib scripts can name our pieces: the trainables
here, the env names in :mod:`rllib_damarl.integration.env_factory`."""

from __future__ import annotations

from ray.tune.registry import TRAINABLE_CLASS, _global_registry, register_trainable

from rllib_damarl.algorithms.dama_ddpg import DAMADDPG
from rllib_damarl.algorithms.dama_ppo import DAMAPPO
from rllib_damarl.integration.env_factory import ensure_envs_registered, register_envs

TRAINABLES = {"DAMADDPG": DAMADDPG, "DAMAPPO": DAMAPPO}


def register() -> dict[str, list[str]]:
    """Registers the Tune trainables ``"DAMADDPG"`` and ``"DAMAPPO"`` and every env name (idempotent;
    also run on ``import rllib_damarl``). Afterwards ``tune.Tuner("DAMADDPG", param_space=config)`` and
    ``config.environment("damarl/mpe_spread")`` work in any script that imported the package."""
    for name, trainable in TRAINABLES.items():
        register_trainable(name, trainable)
    return {"trainables": list(TRAINABLES), "envs": register_envs()}


def ensure_registered() -> None:
    """Registers again if Tune's registry lost our names (``ray.shutdown()`` empties it)."""
    if not all(_global_registry.contains(TRAINABLE_CLASS, name) for name in TRAINABLES):
        register()
    ensure_envs_registered()
