"""MPEBatch, E mpe2 worlds stepped with one call: the same observations, rewards, truncations, touches
and world states as each env's own (MPEStep) step, bit for bit, for the paper's three scenarios."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rllib_damarl import MPEEnv
from rllib_damarl.envs.mpe_batch import MPEBatch, batch_unsupported
from tests.test_mpe_step import SCENARIO_CONFIGS, WORLDS


def _play_both(scenario: str, cfg: dict, n_envs: int, episodes: int, seed: int, spread: float = 1.0) -> dict:
    """Steps n_envs envs one by one (the reference) and copies of them through one MPEBatch; asserts
    every output and world state equal bit for bit; returns what the episodes exercised."""
    ref = [MPEEnv(scenario, **cfg) for _ in range(n_envs)]
    mine = [MPEEnv(scenario, **cfg) for _ in range(n_envs)]
    batch = None
    rng = np.random.default_rng(seed)
    seen = {"contacts": 0, "outside": 0, "fast": 0, "penalty": 0}
    names = ref[0].possible_agents
    for episode in range(episodes):
        for i in range(n_envs):
            for env in (ref[i], mine[i]):
                env.reset(seed=seed * 1000 + episode * n_envs + i)
        if batch is None:
            batch = MPEBatch([env._mpe_step for env in mine])
        else:
            for i in range(n_envs):
                batch.load(i)
        while ref[0].agents:
            raw = [
                {
                    a: int(rng.integers(env.action_spaces[a].n))
                    if a in env._discrete
                    else rng.uniform(0.5 - spread, 0.5 + spread, env.action_spaces[a].shape).astype(np.float32)
                    for a in names
                }
                for env in ref
            ]
            outs = [env.step(acts) for env, acts in zip(ref, raw)]
            order = batch.names  # mpe2's agent order
            env_actions = [np.stack([mine[i]._to_env_action(a, raw[i][a]) for i in range(n_envs)]) for a in order]
            obs, rewards, truncated = batch.step(env_actions)
            touches = batch.touches() if scenario == "tag" else None
            for i, (o, r, _, trunc, _) in enumerate(outs):
                for j, a in enumerate(order):
                    assert obs[j][i].dtype == o[a].dtype and obs[j][i].tobytes() == o[a].tobytes(), (episode, i, a)
                    assert np.float64(rewards[j][i]).tobytes() == np.float64(r[a]).tobytes(), (episode, i, a)
                    assert bool(truncated[i]) == trunc[a]
                if scenario == "tag":
                    assert touches[i] == ref[i].touches()
                batch.write_back(i)
                for x, y in zip(mine[i].world.entities, ref[i].world.entities):
                    for part in ("p_pos", "p_vel"):
                        assert getattr(x.state, part).tobytes() == getattr(y.state, part).tobytes(), (x.name, part)
            seen["contacts"] += int(np.sum(touches)) if touches is not None else 0
            seen["outside"] += int(np.any(np.abs(batch.px[:, : len(order)]) > 1.0))
            seen["penalty"] += scenario == "spread" and any(len(set(o[1].values())) > 1 for o in outs)
            seen["fast"] += any(
                e.max_speed is not None and np.hypot(*e.state.p_vel) >= e.max_speed * (1 - 1e-9)
                for env in ref
                for e in env.world.agents
            )
    return seen


@pytest.mark.parametrize("scenario, cfg", SCENARIO_CONFIGS)
def test_mpe_batch_is_each_envs_step_bit_for_bit(scenario, cfg):
    seen = _play_both(scenario, cfg, n_envs=5, episodes=6, seed=0)
    if scenario == "tag":  # contacts, the boundary penalty's exp branch and the speed clip ran
        assert seen["contacts"] > 0 and seen["outside"] > 0 and seen["fast"] > 0, seen
    if scenario == "spread":  # collision penalties made the agents' rewards differ
        assert seen["penalty"] > 0, seen


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**WORLDS, n_envs=st.integers(1, 9))
def test_mpe_batch_property_same_as_each_env(scenario, dt, paper_dynamics, seed, spread, n_envs, max_cycles):
    cfg = {"dt": dt, "paper_dynamics": paper_dynamics, "max_cycles": max_cycles}
    _play_both(scenario, cfg, n_envs=n_envs, episodes=2, seed=seed, spread=spread)


def test_mpe_batch_refuses_worlds_it_cannot_step_together():
    a, b = MPEEnv("spread"), MPEEnv("spread", N=4)
    assert "different scenarios or settings" in batch_unsupported([a._mpe_step, b._mpe_step])
    assert batch_unsupported([]) == "no envs"
    with pytest.raises(ValueError, match="MPEBatch cannot step these envs together: sub-envs of different"):
        MPEBatch([a._mpe_step, b._mpe_step])
