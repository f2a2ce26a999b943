"""The ``env_config`` of the registered delayed env (``"damarl/delayed"``), and its one owner.

:func:`~rllib_damarl.with_delays` writes it, the registered creator reads it to build the world,
and whoever needs to know what a config (or a checkpoint's config) does to the env reads it here:
DAMA-DDPG's validation, evaluation, plotting. The layout (a plain dict, so Ray Tune can search
inside it)::

    {"env": <the user's env: registered name, MultiAgentEnv class or creator>,
     "env_config": {<the user's env_config>},
     "delays": {<DelayConfig keywords: action_delay, observation_delay, ...>},
     "policy_of": {agent id: policy id},
     "aware": bool or {policy or agent id: bool},
     "observe_delay": bool or {policy or agent id: bool},
     <any other key>: <a later change to the user's env_config>}

Changes after ``with_delays`` take effect: RLlib's ``config.environment(env_config={...})`` merges
its keys into the top level of this dict, so every key other than the six above is read as the
user's env_config, over the one ``with_delays`` stored (and so does a Tune search space placed
there). The six names are taken: a user env option named ``env``, ``env_config``, ``delays``,
``policy_of``, ``aware`` or ``observe_delay`` must be set before ``with_delays``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from rllib_damarl.delays.config import AgentID, DelayConfig, PolicyID

DELAYED_ENV = "damarl/delayed"
DELAYED_SINGLE_ENV = "damarl/delayed_single"  # the same world as a gymnasium env, for single-agent configs
KEYS = ("env", "env_config", "delays", "policy_of", "aware", "observe_delay")


@dataclasses.dataclass(frozen=True)
class DelayedEnvConfig:
    """What ``"damarl/delayed"`` is configured with (see the module docstring)."""

    env: Any
    env_config: Mapping[str, Any]
    delays: DelayConfig
    policy_of: Mapping[AgentID, PolicyID] | None = None
    aware: bool | Mapping[Any, bool] = True
    observe_delay: bool | Mapping[Any, bool] = False

    def to_env_config(self) -> dict:
        return {
            "env": self.env,
            "env_config": dict(self.env_config),
            "delays": self.delays.to_dict(),
            "policy_of": None if self.policy_of is None else dict(self.policy_of),
            "aware": self.aware,
            "observe_delay": self.observe_delay,
        }

    @classmethod
    def from_env_config(cls, env_config: Mapping[str, Any]) -> DelayedEnvConfig:
        if "env" not in env_config:
            raise ValueError(
                f"the env_config of {DELAYED_ENV!r} needs 'env' (the env to delay); got "
                f"{sorted(map(str, env_config))}: build it with with_delays(config, ...)"
            )
        later = {k: v for k, v in env_config.items() if k not in KEYS}  # changes made after with_delays
        return cls(
            env=env_config["env"],
            env_config={**dict(env_config.get("env_config") or {}), **later},
            delays=DelayConfig.from_dict(env_config.get("delays") or {}),
            policy_of=env_config.get("policy_of"),
            aware=env_config.get("aware", True),
            observe_delay=env_config.get("observe_delay", False),
        )

    @classmethod
    def of(cls, config: Any) -> DelayedEnvConfig | None:
        """The delayed-env config of an AlgorithmConfig (or of Tune's params dict), None if its env
        is not the delayed env."""
        env, env_config = (
            (config.get("env"), config.get("env_config"))
            if isinstance(config, Mapping)
            else (config.env, config.env_config)
        )
        return cls.from_env_config(env_config or {}) if env in (DELAYED_ENV, DELAYED_SINGLE_ENV) else None


def trial_name(trial: Any) -> str:
    """Ray Tune's default trial name (``<trainable>_<env>_<trial id>``) with the user's env in place
    of ``"damarl/delayed"``; the trial's directory takes it too. Pass it as
    ``tune.TuneConfig(trial_name_creator=rllib_damarl.trial_name)`` (``damarl train`` does)."""
    config = trial.config
    env = config.get("env")
    spec = DelayedEnvConfig.of(config) if isinstance(config, Mapping) else None
    if spec is not None:
        env = spec.env
    if callable(env):  # a class or creator given instead of a registered name
        env = getattr(env, "__name__", type(env).__name__)
    name = trial.trainable_name if env is None else f"{trial.trainable_name}_{env}"
    return f"{name}_{trial.trial_id}".replace("/", "_").replace(":", "_")
