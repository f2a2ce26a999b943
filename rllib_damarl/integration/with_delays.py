"""``with_delays``: one delay configuration applied to any RLlib ``AlgorithmConfig``.

It wires both halves from the same :class:`~rllib_damarl.delays.config.DelayConfig`:

* the world: ``config.env`` becomes ``"damarl/delayed"``, a :class:`DelayedMultiAgentEnv` around the
  original env, with the delays in ``env_config["delays"]`` (so Ray Tune can sweep them, e.g.
  ``action_delay=tune.grid_search([0, 1, 3])``);
* the agent: a :class:`PendingActions` env-to-module connector built on every env runner from the
  delays of that runner's own env (after any connector pieces the config already had). It also
  flattens non-Box observations (Discrete one-hot, Dict and Tuple concatenated), for every agent.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from ray.rllib.algorithms.algorithm_config import AlgorithmConfig
from typing_extensions import Unpack

from rllib_damarl.delays.config import (
    AgentID,
    DelayConfig,
    DelayKeywords,
    PolicyID,
    check_episode_length,
    first_choice,
    has_search_space,
    resolve_awareness,
    resolve_spec,
)
from rllib_damarl.delays.pending_actions import PendingActions, flat_observation_space
from rllib_damarl.delays.single_agent import SingleAgentAsMultiAgent
from rllib_damarl.integration.env_config import DELAYED_ENV, DELAYED_SINGLE_ENV, DelayedEnvConfig
from rllib_damarl.integration.env_factory import make_env


class DelayAwareConnectorFactory:
    """The ``env_to_module_connector`` callable that :func:`with_delays` installs.

    On an env runner with an env it returns the previous pieces (if any) followed by a
    :class:`PendingActions` configured from that env's delays and delay awareness (both travel in
    ``env_config``, so Tune can sweep them). A runner without an env (the local runner when
    sampling is remote) takes its spaces from a remote runner and never samples, so it gets the
    previous pieces only.
    """

    def __init__(self, previous: Callable | None = None):
        self.previous = previous

    def __call__(self, env, spaces=None, device=None):
        pieces = []
        if self.previous is not None:
            prev = self.previous(env, spaces, device)
            pieces.extend(prev if isinstance(prev, (list, tuple)) else [prev])
        if env is not None:
            pieces.append(PendingActions.for_env(env))
        return pieces


def policy_id_of(config: AlgorithmConfig, agent_id: AgentID) -> PolicyID:
    """``config.policy_mapping_fn(agent_id, None)``: the agent's policy before any episode exists
    (RLlib's default mapping takes a third argument, ``worker``, unlike the ones users write)."""
    fn = config.policy_mapping_fn
    return fn(agent_id, None, None) if fn is AlgorithmConfig.DEFAULT_POLICY_MAPPING_FN else fn(agent_id, None)


def policy_mapping(config: AlgorithmConfig, agents: list) -> dict[AgentID, PolicyID]:
    """Agent id -> policy id through ``config.policy_mapping_fn``, checked against ``config.policies``."""
    out = {}
    for aid in agents:
        try:
            pid = policy_id_of(config, aid)
        except Exception as e:  # noqa: BLE001 - report which agent and why
            raise ValueError(
                f"policy_mapping_fn failed for agent {aid!r} with episode=None ({e!r}); delays are resolved "
                "per policy before any episode exists, so the mapping must not need the episode"
            ) from e
        if config.policies and pid not in config.policies:
            raise ValueError(
                f"policy_mapping_fn maps agent {aid!r} to {pid!r}, which is not in config.policies "
                f"{sorted(map(str, config.policies))}"
            )
        out[aid] = pid
    return out


def with_delays(
    config: AlgorithmConfig,
    *,
    aware: bool | Mapping[Any, bool] = True,
    observe_delay: bool | Mapping[Any, bool] = False,
    **delays: Unpack[DelayKeywords],
) -> AlgorithmConfig:
    """Applies delays to ``config`` (in place, returned for chaining). Call it after
    ``environment(...)`` and ``multi_agent(...)``.

    Delays are keyed as in :class:`DelayedMultiAgentEnv` (one number, or per agent or per policy
    id); ``aware`` is a bool or per policy/agent: a delay-unaware policy sees the raw observation
    while its agents are still delayed. ``observe_delay`` (bool or per policy/agent, for
    delay-aware ones) adds the delay each pending action was sent with, for delays that vary (see
    :class:`~rllib_damarl.PendingActions`). Delays, ``aware`` and ``observe_delay`` may be Tune search spaces.
    Concrete values are validated now (one probe env is built
    to learn the agents and action spaces); Tune search spaces are validated when Tune has sampled
    them, in each trial's envs.

    Raises:
        ValueError: for bad delays (see :meth:`DelayConfig.resolve`), a config without an env, a
            policy mapping that leaves an agent out, or a second application.
    """
    if config.env is None:
        raise ValueError("call config.environment(env=...) before with_delays(config, ...)")
    if config.env in (DELAYED_ENV, DELAYED_SINGLE_ENV):
        raise ValueError("with_delays was already applied to this config; apply it once, with all delays")
    delays = DelayConfig.from_dict(delays)
    base_env, base_cfg = config.env, dict(config.env_config or {})
    probe = make_env(base_env, first_choice(base_cfg))
    try:
        agents = list(probe.possible_agents or probe.agents)
        action_spaces = {a: probe.get_action_space(a) for a in agents}
        observation_spaces = {a: probe.get_observation_space(a) for a in agents}
        probe_dt = getattr(probe, "dt", None)
        probe_length = getattr(probe, "max_episode_steps", None)
        single = isinstance(probe, SingleAgentAsMultiAgent) and not config.is_multi_agent
    finally:
        probe.close()
    policy_of = policy_mapping(config, agents)
    if (
        not delays.has_search_space()
        and not has_search_space(base_cfg)
        and not has_search_space(aware)
        and not has_search_space(observe_delay)
    ):
        # Validate now; the env's own dt is applied again by each env (it may be swept by Tune).
        resolved = delays.with_dt(probe_dt).resolve(agents, action_spaces, policy_of)
        check_episode_length(resolved, probe_length)
        resolve_spec(resolved, aware, observe_delay, agents, policy_of)
    else:
        for name, flag, default in (("aware", aware, True), ("observe_delay", observe_delay, False)):
            if not has_search_space(flag):
                resolve_awareness(flag, agents, policy_of, name=name, default=default)

    if config._env_to_module_connector is None:
        # PendingActions flattens non-Box observations; one without a flat form fails here, in the
        # driver (pieces of the user's own connector may turn it into something flat first).
        for aid in agents:
            flat_observation_space(observation_spaces[aid], aid)
    config.environment(env=DELAYED_SINGLE_ENV if single else DELAYED_ENV)  # single: a gymnasium env again
    # Replaced, not merged (RLlib's environment() merges): later env_config changes land beside it.
    config.env_config = DelayedEnvConfig(base_env, base_cfg, delays, policy_of, aware, observe_delay).to_env_config()
    config.env_runners(env_to_module_connector=DelayAwareConnectorFactory(previous=config._env_to_module_connector))
    return config
