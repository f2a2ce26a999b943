"""Every bad input is a ValueError that names the agent (or key) and the value."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from ray.rllib.algorithms.ppo import PPOConfig

from rllib_damarl import DelayConfig, DelayedMultiAgentEnv, MPEEnv, PendingActions, with_delays
from tests.probe_env import ProbeEnv

KINDS = {"a": ("box", 2), "b": ("discrete", 3)}


def probe():
    return ProbeEnv({"kinds": KINDS})


def test_negative_delay_names_agent_and_value():
    with pytest.raises(ValueError, match=r"agent 'b'.*-1"):
        DelayedMultiAgentEnv(probe(), action_delay={"a": 1, "b": -1})
    with pytest.raises(ValueError, match=r"agent 'a'.*observation_delay.*-2"):
        DelayedMultiAgentEnv(probe(), observation_delay=-2)


def test_non_finite_or_non_numeric_delay():
    with pytest.raises(ValueError, match=r"agent 'a'.*inf"):
        DelayedMultiAgentEnv(probe(), action_delay={"a": float("inf")})
    with pytest.raises(ValueError, match=r"agent 'a'.*must be a number.*'two'"):
        DelayedMultiAgentEnv(probe(), action_delay={"a": "two"})
    with pytest.raises(ValueError, match="must be a number or a mapping"):
        DelayedMultiAgentEnv(probe(), action_delay="two")


def test_delay_for_an_unknown_agent():
    with pytest.raises(ValueError, match=r"unknown agent or policy 'z'.*value 2"):
        DelayedMultiAgentEnv(probe(), action_delay={"z": 2})


def test_initial_action_outside_the_action_space():
    with pytest.raises(ValueError, match=r"agent 'a'.*initial_action.*outside"):
        DelayedMultiAgentEnv(probe(), action_delay=1, initial_action={"a": np.array([3.0, 0.0])})
    with pytest.raises(ValueError, match=r"agent 'b'.*initial_action 7.*outside"):
        DelayedMultiAgentEnv(probe(), action_delay=1, initial_action={"b": 7})


def test_fractional_delay_with_discrete_actions_needs_a_rounding_mode():
    with pytest.raises(ValueError, match=r"agent 'b'.*1.5 steps.*Discrete.*rounding"):
        DelayedMultiAgentEnv(probe(), action_delay=1.5)
    with pytest.raises(ValueError, match=r"agent 'a'.*observation delay of 0.5"):
        DelayedMultiAgentEnv(probe(), observation_delay={"a": 0.5})


def test_unknown_rounding_mode():
    with pytest.raises(ValueError, match="rounding must be one of"):
        DelayedMultiAgentEnv(probe(), action_delay=1.5, rounding="up")


def test_seconds_without_dt():
    with pytest.raises(ValueError, match=r"action_delay_s=0.4.*no dt"):
        DelayedMultiAgentEnv(probe(), action_delay_s=0.4)


def test_steps_and_seconds_together():
    with pytest.raises(ValueError, match="not both"):
        DelayedMultiAgentEnv(probe(), action_delay=1, action_delay_s=0.1, dt=0.1)


def test_dt_that_disagrees_with_the_env():
    with pytest.raises(ValueError, match=r"dt=0.1 disagrees.*dt=0.2"):
        DelayedMultiAgentEnv(MPEEnv("spread", dt=0.2), action_delay_s=0.4, dt=0.1)
    with pytest.raises(ValueError, match="dt must be a positive"):
        DelayedMultiAgentEnv(probe(), action_delay_s=0.4, dt=-1.0)


def test_agents_sharing_a_policy_must_share_its_delay():
    policy_of = {"a": "team", "b": "team"}
    spaces = probe().action_spaces
    with pytest.raises(ValueError, match=r"'a' and 'b' share policy 'team'.*1 vs 2"):
        DelayConfig(action_delay={"a": 1, "b": 2}).resolve(["a", "b"], spaces, policy_of)
    # Keyed by policy it is fine:
    resolved = DelayConfig(action_delay={"team": 2}).resolve(["a", "b"], spaces, policy_of)
    assert resolved["a"].action_steps == resolved["b"].action_steps == 2


def test_with_delays_checks_policy_sharing_and_awareness():
    base = (
        PPOConfig()
        .environment("damarl/mpe_tag")
        .multi_agent(
            policies={"predator", "prey"},
            policy_mapping_fn=lambda aid, *a, **k: "predator" if aid.startswith("adversary") else "prey",
        )
    )
    with pytest.raises(ValueError, match=r"share policy 'predator'"):
        with_delays(base.copy(copy_frozen=False), action_delay={"adversary_0": 1, "adversary_1": 2})
    with pytest.raises(ValueError, match=r"differ in delay awareness"):
        with_delays(base.copy(copy_frozen=False), action_delay=1, aware={"adversary_0": False})


def test_with_delays_needs_a_complete_policy_mapping():
    cfg = (
        PPOConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies={"agent_0", "agent_1"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )
    with pytest.raises(ValueError, match=r"maps agent 'agent_2' to 'agent_2', which is not in config.policies"):
        with_delays(cfg, action_delay=1)


def test_with_delays_needs_an_env_and_applies_once():
    with pytest.raises(ValueError, match="environment"):
        with_delays(PPOConfig(), action_delay=1)
    cfg = (
        PPOConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies={"agent_0", "agent_1", "agent_2"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )
    with_delays(cfg, action_delay=1)
    with pytest.raises(ValueError, match="already applied"):
        with_delays(cfg, action_delay=2)


def test_unregistered_env_name():
    cfg = PPOConfig().environment("no/such_env")
    with pytest.raises(ValueError, match=r"unknown env .no/such_env.: give a registered env name"):
        with_delays(cfg, action_delay=1)


def test_damarl_env_names_survive_a_registry_reset():
    """ray.shutdown() empties Tune's registry; our own env names are registered again on demand."""
    from ray.tune.registry import ENV_CREATOR, _global_registry

    from rllib_damarl.integration.env_factory import make_env

    _global_registry.unregister(ENV_CREATOR, "damarl/stop_on_target")
    env = make_env("damarl/stop_on_target")
    assert env.possible_agents
    env.close()


def test_wrapping_something_that_is_not_a_multi_agent_env():
    with pytest.raises(TypeError, match="MultiAgentEnv"):
        DelayedMultiAgentEnv(gym.make("CartPole-v1"), action_delay=1)


def test_action_for_an_agent_without_observation():
    env = DelayedMultiAgentEnv(probe(), action_delay=1)
    env.reset()
    with pytest.raises(ValueError, match=r"agent 'z'"):
        env.step({"a": np.zeros(2, np.float32), "b": 0, "z": 1})


def test_unsupported_action_space():
    env = probe()
    env.action_spaces["a"] = gym.spaces.Dict({"x": gym.spaces.Discrete(2)})
    with pytest.raises(ValueError, match=r"agent 'a'.*not supported"):
        DelayedMultiAgentEnv(env, action_delay=1)


def test_pending_actions_needs_observations_with_a_flat_form():
    env = probe()
    obs = dict(env.observation_spaces, a=gym.spaces.Graph(gym.spaces.Box(0, 1, (2,)), None))
    with pytest.raises(ValueError, match=r"agent 'a': its observation space Graph\(.*has no fixed-size flat form"):
        PendingActions(gym.spaces.Dict(obs), gym.spaces.Dict(env.action_spaces), action_delay=1)


def test_bad_mpe_env_config():
    with pytest.raises(ValueError, match=r"unknown env_config keys \['bogus'\]"):
        MPEEnv("spread", bogus=1)
    with pytest.raises(ValueError, match="unknown MPE scenario"):
        MPEEnv("soccer")
    with pytest.raises(ValueError, match="dt must be a positive"):
        MPEEnv("spread", dt=0)
    with pytest.raises(ValueError, match=r"continuous_actions names unknown agents \['nobody'\]"):
        MPEEnv("speaker_listener", continuous_actions={"nobody": False})


def test_unknown_delay_keys_in_env_config():
    with pytest.raises(ValueError, match=r"unknown delay keys \['action_lag'\]"):
        DelayConfig.from_dict({"action_lag": 1})


def test_a_misspelt_delay_keyword_names_the_known_ones_in_every_entry_point():
    known = r"the delay keywords are \['action_delay', 'observation_delay', 'action_delay_s'"
    with pytest.raises(ValueError, match=r"unknown delay keys \['action_dealy'\]; " + known):
        DelayedMultiAgentEnv(probe(), action_dealy=1)
    with pytest.raises(ValueError, match=r"unknown delay keys \['action_dealy'\]"):
        PendingActions(action_dealy=1)
    with pytest.raises(ValueError, match=r"unknown delay keys \['action_dealy'\]"):
        with_delays(PPOConfig().environment("damarl/mpe_spread"), action_dealy=1)


def test_the_delay_keywords_are_the_delay_config_fields():
    import dataclasses

    from rllib_damarl.delays.config import DELAY_KEYWORDS, DelayKeywords

    assert DELAY_KEYWORDS == tuple(f.name for f in dataclasses.fields(DelayConfig))
    assert tuple(DelayKeywords.__annotations__) == DELAY_KEYWORDS  # the **kwargs type lists the same, in order


def test_messages_name_what_is_wrong():
    """A typo in a delay model's keys is named (with the key it resembles), not taken for an unknown
    agent; a non-numeric probs table names probs; a bad awareness says what it must be."""
    for delay in ({"uniform": [0, 2], "pre": "step"}, {"a": {"uniform": [0, 2], "pre": "step"}}):
        with pytest.raises(ValueError, match=r"unknown key\(s\) 'pre' \(did you mean 'per'\?\)"):
            DelayedMultiAgentEnv(probe(), action_delay=delay)
    with pytest.raises(ValueError, match=r"unknown key\(s\) 'zzz'$"):
        DelayedMultiAgentEnv(probe(), action_delay={"uniform": [0, 2], "zzz": 1})
    with pytest.raises(ValueError, match=r"RandomDelay\(probs\) must be 3 probabilities .* got \['a', 'b', 'c'\]"):
        DelayedMultiAgentEnv(probe(), action_delay={"uniform": [0, 2], "probs": ["a", "b", "c"]})
    with pytest.raises(ValueError, match=r"aware must be True, False or a mapping, got 'maybe'"):
        DelayedMultiAgentEnv(probe(), action_delay=1, aware="maybe")
