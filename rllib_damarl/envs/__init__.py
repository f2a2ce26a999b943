"""The tasks: the paper's MPE scenarios, the unsignalized intersection and a minimal delayed task.
Their registered names live in :mod:`rllib_damarl.integration.env_factory`. ``IntersectionEnv`` is imported on
first use: highway-env (with pygame and matplotlib, about 3 s) loads only for users who drive."""

from __future__ import annotations

from rllib_damarl.envs.mpe import SCENARIOS, MPEEnv
from rllib_damarl.envs.stop_on_target import StopOnTargetEnv

MPE_ENVS = {f"damarl/mpe_{name}": name for name in SCENARIOS}


def __getattr__(name: str):
    if name == "IntersectionEnv":  # highway-env (with pygame and matplotlib, ~3 s) loads on first use only
        from rllib_damarl.envs.intersection import IntersectionEnv

        return IntersectionEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["IntersectionEnv", "MPEEnv", "MPE_ENVS", "StopOnTargetEnv"]
