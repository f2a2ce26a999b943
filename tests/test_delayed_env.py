"""Property tests of the delayed world's semantics against a reference (ProbeEnv records what it
executed and emitted; the reference below says what the wrapper must deliver)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rllib_damarl import DelayedMultiAgentEnv, MPEEnv
from tests.probe_env import ProbeEnv

PROPERTY = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def games(draw, max_agents=3, fractional=False):
    n = draw(st.integers(1, max_agents))
    names = [f"p{i}" for i in range(n)]
    kinds, ends, appears, k, d, init = {}, {}, {}, {}, {}, {}
    horizon = draw(st.integers(1, 9))
    for a in names:
        box = fractional or draw(st.booleans())
        kinds[a] = ("box", draw(st.integers(1, 3))) if box else ("discrete", draw(st.integers(2, 4)))
        if fractional:
            k[a] = draw(st.sampled_from([0, 0.25, 0.5, 1, 1.5, 2.75, 3, 4.2]))
        else:
            k[a] = draw(st.integers(0, 5))
        d[a] = draw(st.integers(0, 3))
        if draw(st.booleans()):
            ends[a] = draw(st.integers(1, horizon))
        if a != names[0] and draw(st.integers(0, 3)) == 0:
            appears[a] = draw(st.integers(1, max(1, horizon - 1)))
        if draw(st.booleans()):
            init[a] = "sample"
    seed = draw(st.integers(0, 2**31 - 1))
    return {"kinds": kinds, "horizon": horizon, "ends": ends, "appears": appears}, k, d, init, seed


def run_episode(env_cfg, k, d, init_spec, seed):
    probe = ProbeEnv(env_cfg)
    rng = np.random.default_rng(seed)
    init = {}
    for a in init_spec:
        sp = probe.action_spaces[a]
        sp.seed(int(rng.integers(1 << 30)))
        init[a] = sp.sample()
    env = DelayedMultiAgentEnv(probe, action_delay=k, observation_delay=d, initial_action=init or None)
    for sp in probe.action_spaces.values():
        sp.seed(int(rng.integers(1 << 30)))
    obs, infos = env.reset(seed=seed)
    acting = set(obs)
    out = {a: {"obs": [], "rew": [], "info": [], "flags": [], "chosen": []} for a in probe.possible_agents}
    for a, o in obs.items():
        out[a]["obs"].append(o)
        out[a]["info"].append(infos[a])
    for _ in range(100):
        actions = {a: probe.action_spaces[a].sample() for a in sorted(acting)}
        for a, u in actions.items():
            out[a]["chosen"].append(np.array(u, copy=True))
        obs, rew, term, trunc, infos = env.step(actions)
        acting = {a for a in obs if not (term.get(a) or trunc.get(a))}
        for a, o in obs.items():
            if not out[a]["obs"]:  # appeared later: its first observation
                out[a]["obs"].append(o)
                out[a]["info"].append(infos[a])
                continue
            out[a]["obs"].append(o)
            out[a]["rew"].append(rew[a])
            out[a]["info"].append(infos[a])
            out[a]["flags"].append((term[a], trunc[a]))
        if term["__all__"] or trunc["__all__"]:
            break
    else:
        raise AssertionError("episode did not end")
    return env, probe, out


def expected_executed(delay, chosen, j):
    """Action executed at the agent's own step j (0-based) for chosen actions ``chosen``."""
    whole, f = delay.whole_steps, delay.fraction
    seq = [delay.initial_action] * delay.queue_length + list(chosen)
    # seq index of u_{j - whole} is j - whole + queue_length
    newest = seq[j - whole + delay.queue_length]
    if f == 0:
        return newest
    older = seq[j - whole - 1 + delay.queue_length]
    return f * np.asarray(older, np.float64) + (1 - f) * np.asarray(newest, np.float64)


def end_padding(env, probe) -> dict:
    """Per agent, the end-padding steps the reference expects: once the env ends (wall step E),
    every agent still in the episode waits until the last of them is through its delayed outputs."""
    through = {}  # wall step of each ended agent's last delayed output
    for a, log in probe.log.items():
        if log["flags"] and any(log["flags"][-1]):
            through[a] = probe.appears.get(a, 0) + len(log["executed"]) + env.delays[a].observation_steps
    aligned = {a: t for a, t in through.items() if t >= probe.t}
    last = max(aligned.values(), default=0)
    return {a: last - t for a, t in aligned.items()}


def check_agent(env, probe, out, a, pad: int = 0):
    delay = env.delays[a]
    log, got = probe.log[a], out[a]
    if not log["obs"]:
        assert not got["obs"]
        return
    L = len(log["executed"])  # steps the world simulated for this agent
    dd = delay.observation_steps
    # 1. The world executed the oldest queued action (initial actions first).
    for j in range(L):
        want = expected_executed(delay, got["chosen"], j)
        np.testing.assert_allclose(
            np.asarray(log["executed"][j], np.float64), np.asarray(want, np.float64), rtol=1e-6, atol=1e-6
        )
    ended = bool(log["flags"]) and any(log["flags"][-1])
    n_delivered = L + dd + pad if ended else L
    # 2. Observation s (after s of the agent's steps) is the raw observation from s - d steps ago,
    #    padded with the first observation at the start and the final one at the end; rewards
    #    likewise (0 while padding).
    assert len(got["obs"]) == n_delivered + 1, (len(got["obs"]), L, dd, pad, ended)
    for s, o in enumerate(got["obs"]):
        np.testing.assert_array_equal(o, log["obs"][min(max(s - dd, 0), L)])
    for s, r in enumerate(got["rew"], start=1):
        assert r == (log["rew"][s - dd - 1] if 1 <= s - dd <= L else 0.0)
    if ended:
        assert math.isclose(sum(got["rew"]), sum(log["rew"]), rel_tol=1e-9)
        # 3. The final flags arrive with the last delivered observation, nothing before it.
        assert got["flags"][-1] == log["flags"][-1]
        assert not any(any(fl) for fl in got["flags"][:-1])
    # 4. Pending actions: the last ceil(k)+d chosen actions, oldest first, initial-padded.
    P = delay.pending_length
    for s, info in enumerate(got["info"]):
        hist = [delay.initial_action] * P + got["chosen"][:s]
        want = hist[len(hist) - P :] if P else []
        assert len(info["pending_actions"]) == P
        for x, y in zip(info["pending_actions"], want):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        if P and s >= 1:
            np.testing.assert_array_equal(np.asarray(info["pending_actions"][-1]), got["chosen"][s - 1])
    # 5. The executed action is in the infos of every simulated step.
    for s, info in enumerate(got["info"][1:], start=1):
        if s <= L:
            np.testing.assert_allclose(
                np.asarray(info["executed_action"], np.float64),
                np.asarray(log["executed"][s - 1], np.float64),
                atol=1e-6,
            )
        else:
            assert "executed_action" not in info


@PROPERTY
@given(games())
def test_delayed_world_matches_reference(game):
    env_cfg, k, d, init, seed = game
    env, probe, out = run_episode(env_cfg, k, d, init, seed)
    pads = end_padding(env, probe)
    for a in probe.possible_agents:
        check_agent(env, probe, out, a, pads.get(a, 0))
    assert env.agents == []


@PROPERTY
@given(games(fractional=True))
def test_fractional_delays_blend_the_two_straddling_actions(game):
    env_cfg, k, d, init, seed = game
    env, probe, out = run_episode(env_cfg, k, d, init, seed)
    pads = end_padding(env, probe)
    for a in probe.possible_agents:
        delay = env.delays[a]
        assert delay.queue_length == math.ceil(k[a] - 1e-9)
        check_agent(env, probe, out, a, pads.get(a, 0))


def test_fraction_zero_reproduces_the_integer_path():
    cfg = {"kinds": {"a": ("box", 2)}, "horizon": 8}
    _, p_int, _ = run_episode(cfg, {"a": 2}, {"a": 0}, {}, 7)
    _, p_float, _ = run_episode(cfg, {"a": 2.0}, {"a": 0}, {}, 7)
    for x, y in zip(p_int.log["a"]["executed"], p_float.log["a"]["executed"]):
        np.testing.assert_array_equal(x, y)


def test_worked_example_one_point_seven_steps():
    """tau = 1.7 steps: executed = 0.3 * u[t-1] + 0.7 * u[t-2] (notes §3.10)."""
    probe = ProbeEnv({"kinds": {"a": ("box", 1)}, "horizon": 6})
    env = DelayedMultiAgentEnv(probe, action_delay=1.7)
    env.reset()
    chosen = [np.array([v], np.float32) for v in (0.1, 0.2, 0.4, 0.8, -0.5, 0.3)]
    for u in chosen:
        env.step({"a": u})
    ex = [float(e[0]) for e in probe.log["a"]["executed"]]
    assert ex[0] == 0.0  # 0.3 * c + 0.7 * c
    assert math.isclose(ex[1], 0.3 * 0.1, rel_tol=1e-5)
    for t in range(2, 6):
        assert math.isclose(ex[t], 0.3 * float(chosen[t - 1][0]) + 0.7 * float(chosen[t - 2][0]), rel_tol=1e-5)


def test_zero_delay_is_the_identity_on_mpe():
    for scenario in ("speaker_listener", "spread", "tag"):
        raw, wrapped = MPEEnv(scenario), DelayedMultiAgentEnv(MPEEnv(scenario), action_delay=0, observation_delay=0)
        o1, i1 = raw.reset(seed=3)
        o2, i2 = wrapped.reset(seed=3)
        rng = np.random.default_rng(0)
        for _ in range(30):
            assert o1.keys() == o2.keys()
            for a in o1:
                np.testing.assert_array_equal(o1[a], o2[a])
            assert all(
                {
                    k: v
                    for k, v in i2[a].items()
                    if k not in ("pending_actions", "executed_action", "action_delay", "pending_delays")
                }
                == i1[a]
                for a in i1
            )
            acts = {a: rng.uniform(0, 1, raw.action_spaces[a].shape).astype(np.float32) for a in o1}
            o1, r1, t1, tr1, i1 = raw.step(acts)
            o2, r2, t2, tr2, i2 = wrapped.step(acts)
            assert r1 == r2 and t1 == t2 and tr1 == tr2
            if t1["__all__"] or tr1["__all__"]:
                o1, i1 = raw.reset(seed=4)
                o2, i2 = wrapped.reset(seed=4)


def test_actions_are_copied_before_use():
    probe = ProbeEnv({"kinds": {"a": ("box", 2)}, "horizon": 5})
    env = DelayedMultiAgentEnv(probe, action_delay=2)
    env.reset()
    u = np.array([0.5, -0.5], np.float32)
    env.step({"a": u})
    u[:] = 9.0  # the caller reuses its buffer
    env.step({"a": np.zeros(2, np.float32)})
    _, _, _, _, info = env.step({"a": np.zeros(2, np.float32)})
    np.testing.assert_array_equal(probe.log["a"]["executed"][2], [0.5, -0.5])
    np.testing.assert_array_equal(info["a"]["executed_action"], [0.5, -0.5])


def test_reset_clears_every_queue():
    probe = ProbeEnv({"kinds": {"a": ("discrete", 3)}, "horizon": 4})
    env = DelayedMultiAgentEnv(probe, action_delay=3, initial_action=1)
    env.reset()
    env.step({"a": 2})
    env.step({"a": 2})
    _, infos = env.reset()
    assert [int(x) for x in infos["a"]["pending_actions"]] == [1, 1, 1]


def test_default_initial_action_is_a_noop_inside_the_space():
    probe = ProbeEnv({"kinds": {"a": ("box", 2)}, "horizon": 3})
    probe.action_spaces["a"] = gym.spaces.Box(np.array([0.2, -1.0], np.float32), np.array([1.0, 1.0], np.float32))
    env = DelayedMultiAgentEnv(probe, action_delay=1)
    np.testing.assert_array_equal(env.delays["a"].initial_action, np.array([0.2, 0.0], np.float32))


def test_delays_in_seconds_resolve_against_dt():
    env = DelayedMultiAgentEnv(MPEEnv("tag", dt=0.2), action_delay_s={"adversary_0": 0.4, "agent_0": 0.2})
    assert env.delays["adversary_0"].action_steps == 2.0
    assert env.delays["agent_0"].action_steps == 1.0
    assert env.delays["adversary_1"].action_steps == 0.0
    probe = ProbeEnv({"kinds": {"a": ("box", 1)}})
    assert DelayedMultiAgentEnv(probe, action_delay_s=0.3, dt=0.2).delays["a"].action_steps == pytest.approx(1.5)


def test_rounding_modes_for_discrete_actions():
    probe = ProbeEnv({"kinds": {"a": ("discrete", 3)}})
    for mode, steps in (("ceil", 2), ("floor", 1), ("nearest", 2)):
        assert DelayedMultiAgentEnv(probe, action_delay=1.5, rounding=mode).delays["a"].action_steps == steps
    assert DelayedMultiAgentEnv(probe, observation_delay=2.4, rounding="nearest").delays["a"].observation_steps == 2
