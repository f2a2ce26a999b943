"""The registered MPE tasks: RLlib's env checks, paper dynamics, agent order, mixed actions, touches."""

from __future__ import annotations

import numpy as np
import pytest
from ray.rllib.utils.pre_checks.env import check_multiagent_environments
from ray.tune.registry import ENV_CREATOR, _global_registry

import rllib_damarl  # noqa: F401  (registers the env names)
from rllib_damarl import DelayedMultiAgentEnv, MPEEnv
from rllib_damarl.envs import MPE_ENVS


def make(name, **cfg):
    return _global_registry.get(ENV_CREATOR, name)(cfg)


@pytest.mark.parametrize("name", sorted(MPE_ENVS))
@pytest.mark.parametrize("delayed", [False, True])
def test_rllib_env_check(name, delayed):
    env = make(name)
    if delayed:
        env = DelayedMultiAgentEnv(env, action_delay=3, observation_delay={env.possible_agents[0]: 1})
    check_multiagent_environments(env)


@pytest.mark.parametrize("name", sorted(MPE_ENVS))
def test_agent_order_is_sorted(name):
    env = make(name)
    assert env.possible_agents == sorted(env.possible_agents)
    obs, _ = env.reset(seed=0)
    assert list(obs) == sorted(obs)


def test_episode_length_and_truncation():
    env = make("damarl/mpe_spread", max_cycles=5)
    env.reset(seed=0)
    for _ in range(5):
        obs, rew, term, trunc, _ = env.step({a: env.action_spaces[a].sample() for a in env.possible_agents})
    assert trunc["__all__"] and not term["__all__"]


def _first_step_displacement(paper_dynamics):
    env = MPEEnv("spread", paper_dynamics=paper_dynamics)
    env.reset(seed=1)
    p0 = env.world.agents[0].state.p_pos.copy()
    push = np.array([0, 0, 1, 0, 0], np.float32)
    env.step({a: push for a in env.possible_agents})
    return env.world.agents[0].state.p_pos - p0


def test_paper_dynamics_remove_mpe2s_one_step_position_lag():
    # mpe2 moves before it accelerates: an action changes the position only a step later.
    np.testing.assert_allclose(_first_step_displacement(False), [0.0, 0.0], atol=1e-12)
    # The original MPE (semi-implicit Euler): v = 0.1 * 5 = 0.5 after one step, x += v * dt = 0.05.
    np.testing.assert_allclose(_first_step_displacement(True), [0.05, 0.0], atol=1e-9)


def test_dt_sets_the_world_timestep():
    env = make("damarl/mpe_tag", dt=0.2)
    assert env.dt == 0.2 and env.world.dt == 0.2


def test_mixed_discrete_and_box_agents_execute_like_mpe2_discrete_mode():
    from mpe2.simple_speaker_listener.simple_speaker_listener import parallel_env

    mixed = MPEEnv("speaker_listener", continuous_actions={"speaker_0": False}, paper_dynamics=False)
    assert mixed.action_spaces["speaker_0"].n == 3
    assert mixed.action_spaces["listener_0"].shape == (5,)
    ref = parallel_env(continuous_actions=False)
    mixed.reset(seed=5)
    ref.reset(seed=5)
    for t in range(10):
        word, move = t % 3, (t % 4) + 1
        onehot = np.eye(5, dtype=np.float32)[move]
        o1, r1, *_ = mixed.step({"speaker_0": word, "listener_0": onehot})
        o2, r2, *_ = ref.step({"speaker_0": word, "listener_0": move})
        for a in o1:
            np.testing.assert_allclose(o1[a], o2[a], atol=1e-6)
            assert r1[a] == pytest.approx(r2[a])


def test_touches_count_predator_prey_contacts_over_the_episode():
    env = MPEEnv("tag", max_cycles=25)
    rng = np.random.default_rng(0)
    total_checked = 0
    for ep in range(20):
        env.reset(seed=ep)
        prey = env.world.agents[-1]
        adv_return = 0.0
        for _ in range(25):
            # Predators rush the prey to make contacts likely.
            acts = {}
            for a, agent in zip(env.possible_agents, sorted(env.world.agents, key=lambda x: x.name)):
                d = prey.state.p_pos - agent.state.p_pos
                acts[a] = np.clip(np.array([0, -d[0], d[0], -d[1], d[1]], np.float32) * 5, 0, 1)
            acts["agent_0"] = rng.uniform(0, 1, 5).astype(np.float32)
            _, rew, *_ = env.step(acts)
            adv_return += rew["adversary_0"]
        # Predators get +10 per contact and no shaping in mpe2, so touches = return / 10.
        assert env.episode_metrics()["touches_per_episode"] == pytest.approx(adv_return / 10)
        total_checked += env.episode_touches
    assert total_checked > 0


def test_rllib_env_check_on_the_registered_delayed_env():
    env = make(
        "damarl/delayed",
        env="damarl/mpe_tag",
        env_config={"dt": 0.2},
        delays={"action_delay_s": {"adversary_0": 0.4}, "observation_delay": 1},
    )
    assert env.delays["adversary_0"].action_steps == 2
    check_multiagent_environments(env)


class _ThroughPettingzoo(MPEEnv):
    """The adapter stepping through pettingzoo's own parallel wrapper chain (the reference)."""

    def _cycle(self, actions):
        return self.par_env.step(actions)


@pytest.mark.parametrize(
    "scenario, cfg",
    [
        ("spread", {}),
        ("spread", {"N": 2, "local_ratio": 0.3, "terminate_on_success": True, "benchmark_data": True}),
        ("tag", {"dt": 0.2}),
        ("tag", {"terminate_on_success": True, "num_adversaries": 3, "num_good": 1}),
        ("speaker_listener", {"continuous_actions": {"speaker_0": False}}),
    ],
)
def test_direct_cycle_steps_exactly_as_pettingzoos_parallel_wrapper(scenario, cfg):
    fast = MPEEnv(scenario, max_cycles=12, fast_step=False, **cfg)
    ref = _ThroughPettingzoo(scenario, max_cycles=12, fast_step=False, **cfg)
    rng = np.random.default_rng(0)
    ended = {"term": 0, "trunc": 0}
    for episode in range(25):
        outs = [env.reset(seed=episode) for env in (fast, ref)]
        assert _same(outs[0], outs[1])
        while fast.agents:
            acts = {}
            for a in fast.agents:
                space = fast.action_spaces[a]
                if a in fast._discrete:
                    acts[a] = int(rng.integers(space.n))
                else:  # out-of-range values too: both clip them
                    acts[a] = rng.uniform(-0.5, 1.5, space.shape).astype(np.float32)
            if cfg.get("terminate_on_success") and episode % 2 == 0:  # head for the goal: episodes end early
                agents = sorted(fast.world.agents, key=lambda x: x.name)
                goals = fast.world.landmarks if scenario == "spread" else [fast.world.agents[-1]] * len(agents)
                for a, agent, goal in zip(fast.possible_agents, agents, goals):
                    if not a.startswith("agent") or scenario == "spread":
                        d = goal.state.p_pos - agent.state.p_pos
                        acts[a] = np.clip(np.array([0, -d[0], d[0], -d[1], d[1]], np.float32) * 5, 0, 1)
            outs = [env.step(acts) for env in (fast, ref)]
            assert _same(outs[0], outs[1])
            assert fast.agents == ref.agents and fast.raw_env.agents == ref.raw_env.agents
        ended["term" if outs[0][2]["__all__"] else "trunc"] += 1
        assert fast.episode_metrics() == ref.episode_metrics()
    if cfg.get("terminate_on_success"):
        assert ended["term"] > 0 and ended["trunc"] > 0, ended  # both ends were exercised
    assert fast.step({}) == ref.step({}) == ({}, {}, {"__all__": True}, {"__all__": True}, {})


def _same(a, b) -> bool:
    """Equal nested outputs, arrays bit for bit (dtype and values)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and a.tobytes() == b.tobytes()
    return type(a) is type(b) and a == b


def test_step_before_reset_is_a_clear_error():
    with pytest.raises(RuntimeError, match="before reset"):
        MPEEnv("spread").step({})
