"""Delay models in the delayed world, each against a reference: ConstantDelay (the plain number),
RandomDelay per episode, per step (the executed-action rule: most recently chosen among the
arrived), conservative (the constant maximum) and shared; seeding, the YAML form, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rllib_damarl import DelayedMultiAgentEnv
from rllib_damarl.delays.config import DelayConfig, default_initial_action
from rllib_damarl.delays.models import ConstantDelay, RandomDelay, parse_model
from rllib_damarl.delays.world import ACTION_DELAY, EXECUTED_ACTION, PENDING_ACTIONS
from tests.probe_env import ProbeEnv

KINDS = {"a": ("box", 2), "b": ("discrete", 3)}


def play(world: DelayedMultiAgentEnv, steps: int, seed: int, action_seed: int = 0):
    """Random actions for ``steps`` steps (one episode); per agent the chosen actions, the delays
    the world reports, what the wrapped env executed, and the published pending actions."""
    rng = np.random.default_rng(action_seed)
    _, infos = world.reset(seed=seed)
    rec = {
        a: {"chosen": [], "delays": [], "pending": [infos[a][PENDING_ACTIONS]], "claimed": []}
        for a in world.possible_agents
    }
    for _ in range(steps):
        actions = {}
        for a, sp in world.action_spaces.items():
            actions[a] = rng.uniform(-1, 1, sp.shape).astype(np.float32) if sp.shape else int(rng.integers(sp.n))
        _, _, term, trunc, infos = world.step(actions)
        for a in world.possible_agents:
            rec[a]["chosen"].append(actions[a])
            rec[a]["delays"].append(infos[a][ACTION_DELAY])
            rec[a]["pending"].append(infos[a][PENDING_ACTIONS])
            rec[a]["claimed"].append(infos[a][EXECUTED_ACTION])
        if trunc["__all__"] or term["__all__"]:
            break
    for a in world.possible_agents:
        rec[a]["executed"] = world.env.log[a]["executed"]
    return rec


def reference_executed(chosen: list, delays: list, initial):
    """The executed-action rule: at step s the action chosen at max{t <= s : t + delay_t <= s},
    or the initial action if none has arrived."""
    out = []
    for s in range(len(chosen)):
        arrived = [t for t in range(s + 1) if t + delays[t] <= s]
        out.append(chosen[max(arrived)] if arrived else initial)
    return out


def same(x, y) -> bool:
    return np.array_equal(np.asarray(x), np.asarray(y))


@st.composite
def random_models(draw, per):
    low = draw(st.integers(0, 2))
    high = draw(st.integers(low, low + 3))
    return RandomDelay(low, high, per=per)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    models=st.fixed_dictionaries({a: random_models("step") for a in KINDS}),
    seed=st.integers(0, 10_000),
    horizon=st.integers(1, 14),
)
def test_per_step_random_delays_execute_the_most_recently_chosen_arrived_action(models, seed, horizon):
    world = DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS, "horizon": horizon}), action_delay=models)
    rec = play(world, horizon, seed)
    for a, model in models.items():
        r, initial = rec[a], default_initial_action(world.action_spaces[a])
        assert all(model.low <= d <= model.high for d in r["delays"])
        expected = reference_executed(r["chosen"], r["delays"], initial)
        assert all(same(e, x) for e, x in zip(expected, r["executed"])), (a, r["delays"])
        assert all(same(e, c) for e, c in zip(expected, r["claimed"]))  # the audit says what ran
        # The delay-aware observation's width is fixed by the maximum: the last `high` chosen actions.
        for s, pending in enumerate(r["pending"]):
            want = ([initial] * model.high + r["chosen"][:s])[-model.high :]
            assert len(pending) == model.high and all(same(p, w) for p, w in zip(pending, want))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(models=st.fixed_dictionaries({a: random_models("episode") for a in KINDS}), seed=st.integers(0, 10_000))
def test_per_episode_random_delays_are_constant_within_an_episode(models, seed):
    world = DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS, "horizon": 9}), action_delay=models)
    seen = {a: set() for a in KINDS}
    for episode in range(6):
        rec = play(world, 9, seed=seed + episode, action_seed=episode)
        for a, model in models.items():
            r = rec[a]
            k = r["delays"][0]
            assert set(r["delays"]) == {k} and model.low <= k <= model.high
            seen[a].add(k)
            initial = default_initial_action(world.action_spaces[a])
            expected = reference_executed(r["chosen"], [k] * len(r["chosen"]), initial)
            assert all(same(e, x) for e, x in zip(expected, r["executed"]))
    for episode in range(30):  # over 36 episodes a range of 2+ values shows more than one (1 - 3^-35)
        rec = play(world, 1, seed=seed + 100 + episode)
        for a in models:
            seen[a].add(rec[a]["delays"][0])
    for a, model in models.items():
        if model.high - model.low >= 2:
            assert len(seen[a]) > 1


def test_constant_delay_model_is_the_plain_number():
    plain = play(DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS, "horizon": 8}), action_delay=2), 8, seed=1)
    model = play(
        DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS, "horizon": 8}), action_delay=ConstantDelay(2)), 8, seed=1
    )
    for a in KINDS:
        for key in ("executed", "pending", "claimed", "delays"):
            assert all(same(x, y) for x, y in zip(plain[a][key], model[a][key])), key
    assert plain["a"]["delays"] == [2] * 8


def test_conservative_mode_executes_the_constant_maximum():
    conservative = DelayedMultiAgentEnv(
        ProbeEnv({"kinds": KINDS, "horizon": 10}), action_delay=RandomDelay(0, 3, per="step", conservative=True)
    )
    constant = DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS, "horizon": 10}), action_delay=3)
    a, b = play(conservative, 10, seed=5), play(constant, 10, seed=5)
    for aid in KINDS:
        assert all(same(x, y) for x, y in zip(a[aid]["executed"], b[aid]["executed"]))
        assert a[aid]["delays"] == [3] * 10  # the delay it executes at


def test_shared_models_draw_one_delay_for_all_agents_and_seeds_reproduce():
    def delays(model, seed):
        rec = play(DelayedMultiAgentEnv(ProbeEnv({"kinds": KINDS, "horizon": 12}), action_delay=model), 12, seed)
        return rec["a"]["delays"], rec["b"]["delays"]

    shared = RandomDelay(0, 4, per="step", shared=True)
    da, db = delays(shared, 3)
    assert da == db and len(set(da)) > 1
    own = RandomDelay(0, 4, per="step")
    ia, ib = delays(own, 3)
    assert ia != ib  # each agent its own stream
    assert delays(own, 3) == (ia, ib) and delays(own, 4) != (ia, ib)


def test_categorical_table():
    world = DelayedMultiAgentEnv(
        ProbeEnv({"kinds": KINDS, "horizon": 10}), action_delay=RandomDelay(1, 3, per="step", probs=[0.0, 1.0, 0.0])
    )
    assert play(world, 10, seed=0)["a"]["delays"] == [2] * 10


def test_yaml_form_and_per_policy_keys():
    assert parse_model({"uniform": [0, 4]}) == RandomDelay(0, 4)
    assert parse_model({"uniform": [1, 2], "per": "step", "shared": True}) == RandomDelay(1, 2, per="step", shared=True)
    assert parse_model({"constant": 2}) == ConstantDelay(2)
    assert parse_model(3) == 3
    spaces = ProbeEnv({"kinds": KINDS}).action_spaces
    resolved = DelayConfig(action_delay={"p": {"uniform": [0, 3], "per": "step"}}).resolve(
        ["a", "b"], spaces, {"a": "p", "b": "q"}
    )
    assert resolved["a"].model == RandomDelay(0, 3, per="step") and resolved["a"].pending_length == 3
    assert resolved["b"].model is None and resolved["b"].pending_length == 0


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: RandomDelay(3, 1), r"low <= high.*empty range"),
        (lambda: RandomDelay(-1, 2), r"low\) must be a whole number of steps >= 0"),
        (lambda: RandomDelay(0, 2.5), r"high\) must be a whole number"),
        (lambda: RandomDelay(0, 2, per="week"), "'episode' or 'step'"),
        (lambda: RandomDelay(0, 2, probs=[0.5, 0.5]), "3 probabilities"),
        (lambda: RandomDelay(0, 1, probs=[0.7, 0.7]), "summing to 1"),
        (lambda: ConstantDelay(-1), "steps >= 0"),
        (lambda: parse_model({"uniform": [0]}), r"\[low, high\]"),
        (lambda: parse_model({"constant": 1, "per": "step"}), "only 'constant'"),
    ],
)
def test_bad_models(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_bad_uses_name_the_agent():
    spaces = ProbeEnv({"kinds": KINDS}).action_spaces
    with pytest.raises(ValueError, match=r"agent 'a'.*observation delays are constant"):
        DelayConfig(observation_delay={"a": RandomDelay(0, 2)}).resolve(["a", "b"], spaces)
    with pytest.raises(ValueError, match=r"agent 'a'.*random delays are given in steps"):
        DelayConfig(action_delay_s={"a": RandomDelay(0, 2)}, dt=0.1).resolve(["a", "b"], spaces)
    with pytest.raises(ValueError, match=r"share policy 'p' but have different delay models"):
        DelayConfig(action_delay={"a": RandomDelay(0, 2), "b": RandomDelay(0, 3)}).resolve(
            ["a", "b"], {"a": spaces["b"], "b": spaces["b"]}, {"a": "p", "b": "p"}
        )


def test_yaml_random_delay_trains_through_the_lean_path():
    """A tuned-example YAML with ``action_delay: {uniform: [0, 3], per: step}``: the world draws,
    and DAMA-DDPG's runner sees observations of the fixed width of the maximum (3 actions)."""
    from rllib_damarl.tune import experiment_file as ef

    exp = {
        "env": "damarl/mpe_spread",
        "run": "DAMADDPG",
        "stop": {"training_iteration": 1},
        "config": {
            "env_config": {"N": 2, "max_cycles": 10},
            "action_delay": {"uniform": [0, 3], "per": "step"},
            "num_envs_per_env_runner": 2,
        },
    }
    config = ef.build_config("x", exp)
    runner = config.env_runner_cls(config=config)
    try:
        samples = runner.sample(num_timesteps=40, random_actions=True)[0]
        obs = samples.columns["agent_0"]["obs"]
        assert obs.shape[-1] == 12 + 3 * 5
        delays = {runner.env.envs[0].unwrapped.delays[a].model for a in ("agent_0", "agent_1")}
        assert delays == {RandomDelay(0, 3, per="step")}
    finally:
        runner.stop()
