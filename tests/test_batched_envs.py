"""BatchedDelayedMPE: an env runner's delayed MPE sub-envs stepped with one call give the per-env
path's observations, delay-aware observations x_i, rewards, flags and audit infos bit for bit; its
write-back leaves sub-envs that go on alike; and it names what it does not support."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rllib_damarl import MPEEnv
from rllib_damarl.delays.keys import ACTION_DELAY, EXECUTED_ACTION, PENDING_ACTIONS, PENDING_DELAYS
from rllib_damarl.delays.pending_actions import PendingActions
from rllib_damarl.delays.world import DelayedMultiAgentEnv
from rllib_damarl.integration.batched_envs import BatchedDelayedMPE, batched_unsupported

AGENTS = {"spread": 3, "tag": 4, "speaker_listener": 2}


def _world(scenario: str, cfg: dict, delays: dict, aware, observe_delay) -> DelayedMultiAgentEnv:
    return DelayedMultiAgentEnv(MPEEnv(scenario, **cfg), action_delay=delays, aware=aware, observe_delay=observe_delay)


def _connector(world: DelayedMultiAgentEnv) -> PendingActions:
    return PendingActions(
        gym.spaces.Dict(world.observation_spaces), gym.spaces.Dict(world.action_spaces), spec=world.delay_spec
    )


def _chosen(world: DelayedMultiAgentEnv, rng: np.random.Generator, n: int) -> dict:
    out = {}
    for aid in world.possible_agents:
        space = world.action_spaces[aid]
        if isinstance(space, gym.spaces.Discrete):
            out[aid] = rng.integers(space.n, size=n)
        else:
            out[aid] = rng.uniform(-0.2, 1.2, (n,) + space.shape).astype(np.float32)  # the runner clips them
            out[aid] = np.clip(out[aid], space.low, space.high)
    return out


def _same_info(mine: dict, ref: dict) -> bool:
    keys = (EXECUTED_ACTION, ACTION_DELAY, PENDING_ACTIONS, PENDING_DELAYS)
    if any(k not in ref for k in keys):
        return False
    ok = np.array_equal(np.asarray(mine[EXECUTED_ACTION]), np.asarray(ref[EXECUTED_ACTION]))
    ok &= mine[ACTION_DELAY] == ref[ACTION_DELAY] and mine[PENDING_DELAYS] == tuple(ref[PENDING_DELAYS])
    ok &= len(mine[PENDING_ACTIONS]) == len(ref[PENDING_ACTIONS])
    return ok and all(np.array_equal(a, b) for a, b in zip(mine[PENDING_ACTIONS], ref[PENDING_ACTIONS]))


def _same_channel(mine, ref) -> bool:
    """Two channels of one agent hold the same state (what a checkpoint of the world would hold)."""

    def flat(ch) -> tuple:
        return (
            [np.asarray(a).tobytes() for a in ch.history],
            list(ch.sent_delays),
            ch.chosen,
            ch.delay,
            ch.whole,
            (ch.latched[0], np.asarray(ch.latched[1]).tobytes()),
            [(c, due, np.asarray(a).tobytes()) for c, due, a in ch.in_flight],
        )

    return flat(mine) == flat(ref)


def _play_both(scenario, cfg, delays, aware, observe_delay, n_envs, episodes, seed, alone_at=None):
    """Steps n_envs delayed worlds one by one (the reference) and copies of them through one
    BatchedDelayedMPE, asserting every output equal; at step ``alone_at`` of each episode the
    batch writes back and env 0 takes one step on its own, then is loaded again."""
    ref = [_world(scenario, cfg, delays, aware, observe_delay) for _ in range(n_envs)]
    mine = [_world(scenario, cfg, delays, aware, observe_delay) for _ in range(n_envs)]
    pa = _connector(ref[0])
    rng = np.random.default_rng(seed)
    batched = None
    for episode in range(episodes):
        for i in range(n_envs):
            outs = [env.reset(seed=seed * 100 + episode * n_envs + i) for env in (ref[i], mine[i])]
        if batched is None:
            batched = BatchedDelayedMPE(mine, pa._augmentations)
        else:
            for i in range(n_envs):
                batched.load(i)
        t, kept = 0, []  # the episode's infos, compared again at its end: copies that later steps leave alone
        while ref[0].agents:
            chosen = _chosen(ref[0], rng, n_envs)
            if t == alone_at:  # sub-env 0 on its own for a step: the write-back is a complete state
                for i in range(n_envs):
                    batched.write_back(i)
                    for aid, ch in ref[i]._channels.items():
                        assert _same_channel(mine[i]._channels[aid], ch), (episode, t, i, aid)
                a0 = {aid: chosen[aid][0] for aid in chosen}
                o_ref, o_mine = ref[0].step(a0), mine[0].step(a0)
                for part_ref, part_mine in zip(o_ref[:4], o_mine[:4]):
                    assert {k: np.asarray(v).tobytes() for k, v in part_ref.items()} == {
                        k: np.asarray(v).tobytes() for k, v in part_mine.items()
                    }
                for i in range(1, n_envs):
                    ref[i].step({aid: chosen[aid][i] for aid in chosen})
                    mine[i].step({aid: chosen[aid][i] for aid in chosen})
                for i in range(n_envs):
                    batched.load(i)
                t += 1
                continue
            outs = [env.step({aid: chosen[aid][i] for aid in chosen}) for i, env in enumerate(ref)]
            x, rewards, truncated = batched.step(chosen)
            for i, (obs, rew, term, trunc, infos) in enumerate(outs):
                info_mine = batched.infos(i)
                for aid in ref[0].possible_agents:
                    o = batched.observations[aid][i]
                    assert o.dtype == obs[aid].dtype and o.tobytes() == obs[aid].tobytes(), (episode, t, i, aid)
                    x_ref = np.asarray(pa.augment_from_info(aid, obs[aid], infos[aid], False), np.float32).reshape(-1)
                    assert x[aid][i].tobytes() == x_ref.tobytes(), (episode, t, i, aid)
                    assert np.float64(rewards[aid][i]).tobytes() == np.float64(rew[aid]).tobytes()
                    assert not term[aid] and bool(truncated[i]) == trunc[aid]
                    assert _same_info(info_mine[aid], infos[aid]), (info_mine[aid], infos[aid])
                    kept.append((info_mine[aid], infos[aid]))
                assert trunc["__all__"] == bool(truncated[i]) and not term["__all__"]
            t += 1
        assert all(_same_info(m, r) for m, r in kept)
        assert not any(
            isinstance(a, np.ndarray) and a.flags.writeable for m, _ in kept for a in m[PENDING_ACTIONS]
        )  # read-only, as the per-env world's
        for i in range(n_envs):  # the episode ended: the write-back is the ended world
            batched.write_back(i, ended=True)
            assert mine[i].agents == ref[i].agents == [] and mine[i]._channels == ref[i]._channels == {}
            assert mine[i].env.episode_metrics() == ref[i].env.episode_metrics()
            for a, b in zip(mine[i].env.world.entities, ref[i].env.world.entities):
                assert a.state.p_pos.tobytes() == b.state.p_pos.tobytes()


@pytest.mark.parametrize(
    "scenario, cfg, delays, aware, observe_delay",
    [
        ("spread", {}, 1, True, False),
        ("spread", {"dt": 0.2, "continuous_actions": False}, {"agent_0": 3, "agent_1": 0, "agent_2": 2}, True, True),
        ("spread", {"N": 4}, 2, {"agent_0": False}, False),
        ("tag", {"dt": 0.2}, {"adversary_0": 2, "adversary_1": 2, "adversary_2": 2}, True, False),
        ("speaker_listener", {"continuous_actions": {"speaker_0": False}}, 4, True, True),
        ("speaker_listener", {}, 0, True, False),
        ("spread", {}, {"uniform": [0, 3]}, True, True),  # a random delay drawn per episode, per agent
        ("tag", {}, {"uniform": [1, 3], "shared": True}, {"agent_0": False}, False),  # one draw for all
        ("spread", {}, {"uniform": [0, 3], "per": "step"}, True, True),  # a new delay every step, per agent
        ("spread", {"continuous_actions": False}, {"uniform": [0, 4], "per": "step"}, True, False),
        ("tag", {"dt": 0.2}, {"uniform": [1, 2], "per": "step", "shared": True}, True, True),  # one draw per step
        (
            "speaker_listener",
            {"continuous_actions": {"speaker_0": False}},
            {"uniform": [0, 2], "per": "step"},
            True,
            True,
        ),
    ],
)
def test_batched_sub_envs_are_the_per_env_path_bit_for_bit(scenario, cfg, delays, aware, observe_delay):
    _play_both(scenario, cfg, delays, aware, observe_delay, n_envs=4, episodes=3, seed=1, alone_at=7)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), scenario=st.sampled_from(sorted(AGENTS)), seed=st.integers(0, 10_000))
def test_batched_sub_envs_property_same_as_per_env(data, scenario, seed):
    n_agents = AGENTS[scenario]
    names = sorted(MPEEnv(scenario).possible_agents)
    random = st.builds(
        lambda lo, span, per: {"uniform": [lo, lo + span], "per": per},
        st.integers(0, 2),
        st.integers(0, 2),
        st.sampled_from(["episode", "step"]),
    )
    delays = {a: data.draw(st.one_of(st.integers(0, 4), random)) for a in names}
    aware = {a: data.draw(st.booleans()) for a in names}
    observe_delay = {a: aware[a] and data.draw(st.booleans()) for a in names}  # observed by aware agents only
    cfg = {
        "dt": data.draw(st.sampled_from([0.1, 0.2])),
        "max_cycles": data.draw(st.integers(6, 25)),
        "continuous_actions": {a: data.draw(st.booleans()) for a in names},
    }
    assert len(names) == n_agents
    _play_both(
        scenario,
        cfg,
        delays,
        aware,
        observe_delay,
        n_envs=data.draw(st.integers(1, 6)),
        episodes=2,
        seed=seed,
        alone_at=data.draw(st.integers(0, 4)),
    )


@pytest.mark.parametrize(
    "delays, reason",
    [
        (1.5, "fractional delay"),
    ],
)
def test_what_the_batch_does_not_step_stays_per_env(delays, reason):
    worlds = [DelayedMultiAgentEnv(MPEEnv("spread"), action_delay=delays) for _ in range(2)]
    for w in worlds:
        w.reset(seed=0)
    pa = _connector(worlds[0])
    assert reason in batched_unsupported(worlds, pa._augmentations)
    with pytest.raises(ValueError, match=f"BatchedDelayedMPE cannot step these sub-envs: .*{reason}"):
        BatchedDelayedMPE(worlds, pa._augmentations)


def test_observation_delays_and_other_envs_stay_per_env():
    observed = [DelayedMultiAgentEnv(MPEEnv("spread"), action_delay=1, observation_delay=1) for _ in range(2)]
    assert "observation delay" in batched_unsupported(observed, {})
    mixed = [DelayedMultiAgentEnv(MPEEnv("spread"), action_delay=1), DelayedMultiAgentEnv(MPEEnv("spread"))]
    assert "different delays" in batched_unsupported(mixed, {})
    assert "not a DelayedMultiAgentEnv" in batched_unsupported([MPEEnv("spread")], {})
    slow = [DelayedMultiAgentEnv(MPEEnv("spread", fast_step=False), action_delay=1)]
    assert "without fast_step" in batched_unsupported(slow, {})


# -- in the lean env runner -----------------------------------------------------------------------------
CONSTANT = {"speaker_0": 2, "listener_0": 3}


def _runner_game(batched: bool, action_delay: dict = CONSTANT, **training):
    from rllib_damarl import with_delays
    from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig

    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_speaker_listener", env_config={"continuous_actions": {"speaker_0": False}})
        .multi_agent(policies=["listener_0", "speaker_0"], policy_mapping_fn=lambda aid, *a, **k: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=3, rollout_fragment_length=10)
        .training(batched_env_step=batched, exploration_initial_scale=0.3, **training)
        .debugging(seed=4)
    )
    return with_delays(config, action_delay=action_delay, observe_delay={"speaker_0": True})


@pytest.mark.ray
@pytest.mark.parametrize(
    "action_delay",
    [CONSTANT, {"speaker_0": {"uniform": [0, 2], "per": "step"}, "listener_0": 3}],
    ids=["k", "per-step"],
)
def test_the_lean_runner_samples_the_same_rows_batched_or_env_by_env(ray_session, action_delay):
    """Warm-up, exploration (fragments cut episodes mid-way), a sampling state saved mid-episode and
    restored into a new runner (same seed: the same modules), greedy fragments after it, and a greedy
    evaluation by episodes: the same rows and episode metrics with the batched step as env by env."""
    from rllib_damarl.algorithms.dama_ddpg import JointEnvRunner

    def run(batched: bool) -> tuple:
        runner = JointEnvRunner(config=_runner_game(batched, action_delay))
        restored = JointEnvRunner(config=_runner_game(batched, action_delay))
        try:
            rows = [runner.sample(random_actions=True)[0]] + [runner.sample()[0] for _ in range(3)]
            assert (runner.batched_unsupported is None) == batched, runner.batched_unsupported
            assert any(0 < s.length < 25 for s in runner._summaries)  # in the middle of episodes
            state = runner.get_sampling_state()
            after = [runner.sample(explore=False)[0] for _ in range(2)]
            reduced = runner.get_metrics()
            metrics = {k: reduced[k].peek() for k in ("episode_return_mean", "episode_len_mean")}
            rows.append(runner.sample(num_episodes=3, explore=False)[0])
            restored.set_sampling_state(state)
            resumed = [restored.sample(explore=False)[0] for _ in range(2)]
            return rows + after, resumed, after, metrics
        finally:
            runner.stop()
            restored.stop()

    def same(a, b) -> None:
        assert a.env_steps() == b.env_steps() > 0
        for pid in a.columns:
            for col in a.columns[pid]:
                assert a.columns[pid][col].tobytes() == b.columns[pid][col].tobytes(), (pid, col)

    (rows_a, _, _, m_a), (rows_b, resumed_b, after_b, m_b) = run(False), run(True)
    for a, b in zip(rows_a, rows_b):
        same(a, b)
    for a, b in zip(resumed_b, after_b):  # the restored runner went on as the saved one did
        same(a, b)
    assert m_a == m_b and np.isfinite(m_a["episode_return_mean"]) and m_a["episode_len_mean"] == 25
