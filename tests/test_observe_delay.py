"""``observe_delay``: the delay each pending action was sent with, published by the world
(``infos[agent]["pending_delays"]``) and appended by PendingActions; with it the executed action is a
function of the augmented observation (and the next action's draw) under every delay model. Also
the conservative buffer under test delays (``robustness.held``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rllib_damarl import DelayedMultiAgentEnv, PendingActions, RandomDelay
from rllib_damarl.analysis.robustness import held
from rllib_damarl.delays.world import ACTION_DELAY, EXECUTED_ACTION, PENDING_ACTIONS, PENDING_DELAYS
from tests.probe_env import ProbeEnv

KINDS = {"a": ("box", 2), "b": ("discrete", 3)}
MODELS = st.sampled_from(
    [
        1,
        3,
        RandomDelay(0, 3, per="step"),
        RandomDelay(1, 4, per="step"),
        RandomDelay(0, 4),
        RandomDelay(0, 3, per="step", conservative=True),
    ]
)


def executed_from_observation(pending: tuple, delays: tuple, chosen, chosen_delay: int, initial):
    """What the observation says executes at this step: the chosen action if it arrives at once,
    else the most recently chosen pending action with delay <= its age (slot j of n has age n - j)."""
    if chosen_delay == 0:
        return chosen
    n = len(pending)
    arrived = [j for j in range(n) if delays[j] <= n - j]
    return pending[max(arrived)] if arrived else initial


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    models=st.fixed_dictionaries({a: MODELS for a in KINDS}), seed=st.integers(0, 10_000), horizon=st.integers(1, 12)
)
def test_pending_delays_say_which_pending_action_executes(models, seed, horizon):
    world = DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS, "horizon": horizon}), action_delay=models)
    rng = np.random.default_rng(seed)
    _, infos = world.reset(seed=seed)
    for _ in range(horizon):
        actions = {
            a: rng.uniform(-1, 1, sp.shape).astype(np.float32) if sp.shape else int(rng.integers(sp.n))
            for a, sp in world.action_spaces.items()
        }
        before = infos
        _, _, term, trunc, infos = world.step(actions)
        for a in world.possible_agents:
            pending, delays = before[a][PENDING_ACTIONS], before[a][PENDING_DELAYS]
            assert len(delays) == len(pending) == world.delays[a].pending_length
            expected = executed_from_observation(
                pending, delays, actions[a], infos[a][ACTION_DELAY], world.delays[a].initial_action
            )
            np.testing.assert_array_equal(infos[a][EXECUTED_ACTION], expected)
            assert infos[a][PENDING_DELAYS][-1] == infos[a][ACTION_DELAY]  # the newest slot: the action just sent
        if term["__all__"] or trunc["__all__"]:
            break


def test_pending_delays_of_constant_and_per_episode_delays():
    world = DelayedMultiAgentEnv(
        ProbeEnv({"kinds": KINDS, "horizon": 6}), action_delay={"a": 2, "b": RandomDelay(3, 3)}
    )
    _, infos = world.reset(seed=0)
    assert infos["a"][PENDING_DELAYS] == (0, 0) and infos["b"][PENDING_DELAYS] == (0, 0, 0)  # initial actions
    for _ in range(3):
        _, _, _, _, infos = world.step({"a": np.zeros(2, np.float32), "b": 0})
    assert infos["a"][PENDING_DELAYS] == (2, 2) and infos["b"][PENDING_DELAYS] == (3, 3, 3)


def test_pending_actions_appends_the_delays_divided_by_the_maximum():
    world = DelayedMultiAgentEnv(
        ProbeEnv({"kinds": KINDS, "horizon": 6}),
        action_delay={"a": RandomDelay(0, 4, per="step"), "b": 1},
        observe_delay={"a": True},
    )
    conn = PendingActions.for_env(world)
    spaces = conn.recompute_output_observation_space(
        gym.spaces.Dict(world.observation_spaces), gym.spaces.Dict(world.action_spaces)
    )
    raw = {a: world.observation_spaces[a].shape[0] for a in KINDS}
    assert spaces["a"].shape == (raw["a"] + 4 * 2 + 4,) and spaces["b"].shape == (raw["b"] + 1 * 3,)
    obs, infos = world.reset(seed=1)
    for _ in range(3):
        obs, _, _, _, infos = world.step({"a": np.ones(2, np.float32), "b": 2})
    x = conn.augment_from_info("a", obs["a"], infos["a"], at_reset=False)
    np.testing.assert_allclose(x[-4:], np.asarray(infos["a"][PENDING_DELAYS], np.float32) / 4)
    assert spaces["a"].contains(x)
    assert conn.augment_from_info("b", obs["b"], infos["b"], at_reset=False).shape == spaces["b"].shape


def test_observe_delay_needs_a_delay_aware_agent():
    with pytest.raises(ValueError, match=r"agent 'b'.*observe_delay=True needs a delay-aware agent"):
        DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS}), action_delay=1, aware={"b": False}, observe_delay=True)
    with pytest.raises(ValueError, match=r"agent 'a': observe_delay must be True or False, got 'yes'"):
        DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS}), action_delay=1, observe_delay={"a": "yes"})


@pytest.mark.parametrize(
    "test, expected",
    [
        (2, 4),
        (6, 6),
        (RandomDelay(0, 4, per="step"), 4),
        (RandomDelay(0, 3), 4),
        (RandomDelay(5, 6, per="step"), RandomDelay(5, 6, per="step")),
        (RandomDelay(2, 6, per="step"), RandomDelay(4, 6, per="step", probs=[0.6, 0.2, 0.2])),
        (RandomDelay(0, 8, per="step", conservative=True), 8),
    ],
)
def test_a_conservative_buffer_holds_test_delays_to_its_maximum(test, expected):
    got = held(test, 4)
    if isinstance(expected, RandomDelay):
        assert (got.low, got.high, got.per) == (expected.low, expected.high, expected.per)
        np.testing.assert_allclose(got.probs or [1 / 2] * 2, expected.probs or [1 / 2] * 2)
    else:
        assert got == expected
