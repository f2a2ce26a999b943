"""The delay-aware observation inside RLlib's own env runner: episodes hold the augmented
observations, right at episode start, across chunk boundaries, in warm-up and in policy units."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

from rllib_damarl import DelayedMultiAgentEnv, PendingActions, with_delays
from rllib_damarl.delays.config import default_initial_action
from rllib_damarl.delays.spaces import action_encoder
from tests.probe_env import ProbeEnv, encode

KINDS = {"a": ("box", 2), "b": ("discrete", 3), "c": ("box", 1)}


def probe_config(k, horizon=7, lookback=1, fragment=3, normalize=False, **delay_kwargs):
    cfg = (
        PPOConfig()
        .environment(ProbeEnv, env_config={"kinds": KINDS, "horizon": horizon})
        .multi_agent(policies=set(KINDS), policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, rollout_fragment_length=fragment, episode_lookback_horizon=lookback)
        .environment(normalize_actions=normalize, clip_actions=not normalize)
    )
    return with_delays(cfg, action_delay=k, **delay_kwargs)


def collect(runner, n_calls, random_actions):
    """All episode chunks of ``n_calls`` sample() calls, grouped by episode id, in order."""
    chunks: dict = {}
    for _ in range(n_calls):
        for ep in runner.sample(random_actions=random_actions):
            chunks.setdefault(ep.id_, []).append(ep)
    return chunks


def agent_rows(chunks, aid):
    """(observations, actions) of ``aid`` over a whole episode, stitched across chunks."""
    obs, acts = [], []
    for i, ep in enumerate(chunks):
        sa = ep.agent_episodes[aid]
        o = list(sa.get_observations(slice(0, len(sa) + 1)))
        obs.extend(o if i == 0 else o[1:])
        acts.extend(sa.get_actions(slice(0, len(sa))))
    return obs, acts


def check_episode(chunks, k, init=None):
    spaces = ProbeEnv({"kinds": KINDS}).action_spaces
    for aid, sp in spaces.items():
        obs, acts = agent_rows(chunks, aid)
        width = action_encoder(sp)[0]
        raw_dim = 1 + width
        assert all(o.shape == (raw_dim + k[aid] * width,) for o in obs)
        for s, o in enumerate(obs):
            pend = o[raw_dim:].reshape(k[aid], width)
            if s == 0:
                c = encode(sp, init[aid] if init else default_initial_action(sp))
                np.testing.assert_array_equal(pend, np.tile(c, (k[aid], 1)))
            if s + 1 < len(obs) and k[aid]:
                # The oldest pending action is the one the world executes next, which the
                # ProbeEnv reports in the raw part of the next observation.
                np.testing.assert_allclose(pend[0], obs[s + 1][1:raw_dim], atol=1e-6)
            if s >= 1 and k[aid]:
                # The newest pending action is the action chosen one step earlier (env units).
                np.testing.assert_allclose(
                    pend[-1],
                    encode(sp, np.clip(acts[s - 1], -1, 1) if sp.__class__.__name__ == "Box" else acts[s - 1]),
                    atol=1e-6,
                )


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    k=st.fixed_dictionaries({a: st.integers(0, 4) for a in KINDS}),
    fragment=st.integers(1, 5),
    random_actions=st.booleans(),
)
def test_episodes_hold_augmented_observations_across_chunks(k, fragment, random_actions):
    """With the default lookback horizon of 1 and chunks as short as one step."""
    runner = MultiAgentEnvRunner(config=probe_config(k, fragment=fragment))
    try:
        chunks = collect(runner, n_calls=8, random_actions=random_actions)
        complete = [c for c in chunks.values() if c[-1].is_done]
        assert complete
        for episode_chunks in complete:
            check_episode(episode_chunks, k)
    finally:
        runner.stop()


def test_initial_actions_fill_the_pending_part_at_episode_start():
    init = {"a": np.array([0.5, -0.25], np.float32), "b": 2, "c": np.array([1.0], np.float32)}
    k = {"a": 2, "b": 3, "c": 1}
    runner = MultiAgentEnvRunner(config=probe_config(k, initial_action=init, fragment=7))
    try:
        chunks = collect(runner, n_calls=2, random_actions=True)
        for episode_chunks in chunks.values():
            if episode_chunks[-1].is_done:
                check_episode(episode_chunks, k, init=init)
    finally:
        runner.stop()


def test_policy_actions_enter_in_the_units_the_env_executes():
    """PPO with normalize_actions=True stores unsquashed-space ACTIONS in the episode; the pending
    actions must be what the env executes (unsquashed and clipped), i.e. what the world reports."""
    k = {"a": 2, "b": 1, "c": 3}
    runner = MultiAgentEnvRunner(config=probe_config(k, normalize=True, fragment=7))
    try:
        chunks = collect(runner, n_calls=3, random_actions=False)
        for episode_chunks in chunks.values():
            for aid in KINDS:
                obs, _ = agent_rows(episode_chunks, aid)
                sp = ProbeEnv({"kinds": KINDS}).action_spaces[aid]
                width = action_encoder(sp)[0]
                for s in range(len(obs) - 1):
                    pend = obs[s][1 + width :].reshape(k[aid], width)
                    np.testing.assert_allclose(pend[0], obs[s + 1][1 : 1 + width], atol=1e-6)
                    assert np.all(pend >= -1 - 1e-6) and np.all(pend <= 1 + 1e-6)
    finally:
        runner.stop()


def test_module_observation_spaces_are_updated():
    k = {"a": 2, "b": 3, "c": 0}
    runner = MultiAgentEnvRunner(config=probe_config(k, observation_delay={"c": 2}))
    try:
        spaces = runner.get_spaces()
        assert spaces["a"][0].shape == (3 + 2 * 2,)
        assert spaces["b"][0].shape == (4 + 3 * 3,)
        assert spaces["c"][0].shape == (2 + 2 * 1,)  # observation delay 2: 2 actions since that obs
        assert runner.module["b"].observation_space.shape == (13,)
    finally:
        runner.stop()


def test_unaware_policies_see_the_raw_observation_while_still_delayed():
    k = {"a": 2, "b": 3, "c": 1}
    runner = MultiAgentEnvRunner(config=probe_config(k, aware={"b": False}))
    try:
        assert runner.get_spaces()["b"][0].shape == (4,)
        assert runner.get_spaces()["a"][0].shape == (7,)
        assert runner.env.envs[0].unwrapped.delays["b"].action_steps == 3
    finally:
        runner.stop()


def test_standalone_connector_with_its_own_delays():
    probe = ProbeEnv({"kinds": KINDS})
    conn = PendingActions(
        probe_spaces_obs := __import__("gymnasium").spaces.Dict(probe.observation_spaces),
        __import__("gymnasium").spaces.Dict(probe.action_spaces),
        action_delay={"a": 1, "b": 2},
    )
    assert conn.augmented_agents == {"a": 1, "b": 2}
    assert conn.observation_space["a"].shape == (3 + 2,)
    assert conn.observation_space["c"] == probe_spaces_obs["c"]


def test_observation_space_bounds_cover_the_action_bounds():
    probe = ProbeEnv({"kinds": {"a": ("box", 2), "b": ("discrete", 3)}})
    import gymnasium as gym

    conn = PendingActions(
        gym.spaces.Dict(probe.observation_spaces), gym.spaces.Dict(probe.action_spaces), action_delay=2
    )
    np.testing.assert_array_equal(conn.observation_space["a"].low[3:], [-1, -1, -1, -1])
    np.testing.assert_array_equal(conn.observation_space["b"].high[4:], np.ones(6))
    np.testing.assert_array_equal(conn.observation_space["b"].low[4:], np.zeros(6))


def test_world_and_connector_disagreeing_fail_loudly():
    cfg = probe_config({"a": 1, "b": 1, "c": 1})
    # A connector configured for other delays than the world's:
    cfg.env_runners(env_to_module_connector=lambda env, spaces, device: PendingActions(action_delay=2))
    runner = MultiAgentEnvRunner(config=cfg)
    try:
        with pytest.raises(ValueError, match="disagree"):
            runner.sample(num_timesteps=2, random_actions=True)
    finally:
        runner.stop()


def test_connector_without_a_delayed_env_explains_itself():
    cfg = (
        PPOConfig()
        .environment(ProbeEnv, env_config={"kinds": KINDS})
        .multi_agent(policies=set(KINDS), policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(
            num_env_runners=0, env_to_module_connector=lambda env, spaces, device: PendingActions(action_delay=1)
        )
    )
    runner = MultiAgentEnvRunner(config=cfg)
    try:
        with pytest.raises(ValueError, match="DelayedMultiAgentEnv"):
            runner.sample(num_timesteps=2, random_actions=True)
    finally:
        runner.stop()


def test_pending_length_with_fractional_and_observation_delays():
    probe = ProbeEnv({"kinds": {"a": ("box", 2)}})
    env = DelayedMultiAgentEnv(probe, action_delay=1.5, observation_delay=2)
    assert env.delays["a"].pending_length == 2 + 2
    _, infos = env.reset()
    assert len(infos["a"]["pending_actions"]) == 4
