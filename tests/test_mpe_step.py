"""MPEStep, mpe2's step on Python floats: the same observations, rewards, flags and world states as
mpe2's own step, bit for bit, for the paper's three scenarios; what it does not support falls
back to mpe2."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rllib_damarl import MPEEnv
from rllib_damarl.envs.mpe_step import MPEStep, logaddexp0, unsupported
from tests.test_mpe_envs import _same


def _actions(env: MPEEnv, rng: np.random.Generator, spread: float) -> dict:
    """Random actions of every live agent, out-of-range values too (both paths clip them)."""
    out = {}
    for a in env.agents:
        space = env.action_spaces[a]
        if a in env._discrete:
            out[a] = int(rng.integers(space.n))
        else:
            out[a] = rng.uniform(0.5 - spread, 0.5 + spread, space.shape).astype(np.float32)
    return out


def _play_both(scenario: str, cfg: dict, episodes: int, seed: int, spread: float = 1.0) -> dict:
    """Steps MPEStep and mpe2 side by side; asserts every output and world state equal bit for
    bit; returns what the episodes exercised."""
    fast, ref = MPEEnv(scenario, **cfg), MPEEnv(scenario, fast_step=False, **cfg)
    assert fast.fast_step and not ref.fast_step
    rng = np.random.default_rng(seed)
    seen = {"contacts": 0, "penalty": 0, "outside": 0, "fast": 0}
    for episode in range(episodes):
        outs = [env.reset(seed=seed * 1000 + episode) for env in (fast, ref)]
        assert _same(outs[0], outs[1])
        while fast.agents:
            acts = _actions(fast, rng, spread)
            outs = [env.step(acts) for env in (fast, ref)]
            assert _same(outs[0], outs[1]), (episode, outs)
            assert fast.agents == ref.agents
            for a, b in zip(fast.world.entities, ref.world.entities):
                for part in ("p_pos", "p_vel"):
                    assert getattr(a.state, part).tobytes() == getattr(b.state, part).tobytes(), (a.name, part)
                if hasattr(a.state, "c"):
                    assert _same(a.state.c, b.state.c)
            assert fast.touches() == ref.touches()
            rewards = outs[0][1]
            seen["contacts"] += fast.touches()
            seen["penalty"] += scenario == "spread" and len(set(rewards.values())) > 1
            seen["outside"] += any(abs(e.state.p_pos).max() > 1.0 for e in fast.world.agents)
            seen["fast"] += any(
                e.max_speed is not None and np.hypot(*e.state.p_vel) >= e.max_speed * (1 - 1e-9)
                for e in fast.world.agents
            )
        assert fast.episode_metrics() == ref.episode_metrics()
    assert _same(fast.step({}), ref.step({}))  # after the episode: nothing, as mpe2 returns it
    return seen


# The scenarios and settings every fast step is checked on (MPEStep here, MPEBatch in test_mpe_batch.py).
SCENARIO_CONFIGS = [
    ("spread", {}),
    ("spread", {"dt": 0.2, "N": 4, "local_ratio": 0.3}),
    ("spread", {"paper_dynamics": False, "continuous_actions": False}),
    ("tag", {"dt": 0.2}),
    ("tag", {"paper_dynamics": False, "num_good": 2, "num_adversaries": 2, "num_obstacles": 3}),
    ("speaker_listener", {}),
    ("speaker_listener", {"continuous_actions": {"speaker_0": False}}),
]


@pytest.mark.parametrize("scenario, cfg", SCENARIO_CONFIGS)
def test_mpe_step_is_mpe2s_step_bit_for_bit(scenario, cfg):
    seen = _play_both(scenario, cfg, episodes=30, seed=0)
    if scenario == "tag":  # contacts, the boundary penalty's exp branch and the speed clip ran
        assert seen["contacts"] > 0 and seen["outside"] > 0 and seen["fast"] > 0, seen
    if scenario == "spread":  # collision penalties made the agents' rewards differ
        assert seen["penalty"] > 0, seen


# The worlds the property tests draw (here and in test_mpe_batch.py): a scenario, its step and
# dynamics, the reset seed, the random actions' spread and the episode length.
WORLDS = dict(
    scenario=st.sampled_from(["spread", "tag", "speaker_listener"]),
    dt=st.sampled_from([0.05, 0.1, 0.2, 0.4]),
    paper_dynamics=st.booleans(),
    seed=st.integers(0, 10_000),
    spread=st.floats(0.05, 2.0),
    max_cycles=st.integers(1, 30),
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**WORLDS)
def test_mpe_step_property_same_as_mpe2(scenario, dt, paper_dynamics, seed, spread, max_cycles):
    _play_both(
        scenario,
        {"dt": dt, "paper_dynamics": paper_dynamics, "max_cycles": max_cycles},
        episodes=2,
        seed=seed,
        spread=spread,
    )


def test_logaddexp0_is_numpys_logaddexp():
    rng = np.random.default_rng(0)
    y = np.concatenate(
        [
            rng.normal(0, 50, 20_000),
            rng.uniform(-800, 800, 20_000),
            rng.normal(0, 1, 20_000),
            [0.0, -0.0, 1e-300, -1e-300, 745.0, -745.0, np.inf, -np.inf],
        ]
    )
    ours = np.array([logaddexp0(float(v)) for v in y])
    assert ours.tobytes() == np.logaddexp(0.0, y).tobytes()
    assert np.isnan(logaddexp0(float("nan")))


@pytest.mark.parametrize(
    "scenario, cfg, reason",
    [
        ("spread", {"curriculum": True}, "curriculum"),
        ("spread", {"terminate_on_success": True}, "terminate_on_success"),
        ("spread", {"benchmark_data": True}, "benchmark_data"),
        ("spread", {"num_agent_neighbors": 1}, "num_agent_neighbors"),
        ("tag", {"radius": 0.5}, "radius"),
    ],
)
def test_what_mpe_step_does_not_support_steps_mpe2_itself(scenario, cfg, reason):
    env = MPEEnv(scenario, **cfg)
    assert not env.fast_step
    assert reason in unsupported(env.raw_env)
    with pytest.raises(ValueError, match=f"MPEStep cannot step this mpe2 env: .*{reason}"):
        MPEStep(env.raw_env, paper_dynamics=True)
    env.reset(seed=0)
    env.step({a: env.action_spaces[a].sample() for a in env.agents})  # mpe2 steps it


def test_fast_step_false_steps_mpe2_and_the_default_steps_mpe_step():
    assert MPEEnv("spread").fast_step and not MPEEnv("spread", fast_step=False).fast_step
    env = MPEEnv("tag")  # before the first reset: the constructor's world, as mpe2 drew it
    for prey in env.world.agents[3:]:  # put the prey on the first predator: one contact
        prey.state.p_pos = env.world.agents[0].state.p_pos.copy()
        prey.state.p_pos[0] += 0.01
    env._mpe_step.load()
    assert env.touches() >= 1
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({a: env.action_spaces[a].sample() for a in env.possible_agents})
