"""Built-in RLlib algorithms (PPO, new API stack) on delayed MPE tasks via with_delays."""

from __future__ import annotations

import numpy as np
import pytest
from ray.rllib.algorithms.ppo import PPOConfig

from rllib_damarl import EpisodeMetrics, with_delays

pytestmark = pytest.mark.ray

SPREAD_AGENTS = ["agent_0", "agent_1", "agent_2"]


def spread_ppo(num_env_runners):
    return (
        PPOConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies=set(SPREAD_AGENTS), policy_mapping_fn=lambda aid, *a, **k: aid)
        .env_runners(num_env_runners=num_env_runners, rollout_fragment_length=100, num_envs_per_env_runner=2)
        .training(train_batch_size_per_learner=200, minibatch_size=100, num_epochs=1)
        .debugging(seed=0)
    )


@pytest.mark.parametrize("num_env_runners", [0, 1])
def test_ppo_trains_on_delayed_spread(ray_session, num_env_runners):
    cfg = with_delays(
        spread_ppo(num_env_runners), action_delay={"agent_0": 1, "agent_1": 3}, observation_delay={"agent_2": 1}
    )
    algo = cfg.build_algo()
    try:
        for _ in range(2):
            result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled"] > 0
        assert np.isfinite(result["env_runners"]["episode_return_mean"])
        # The learner's modules see the augmented observations: 18 + k * 5 (+ d * 5).
        dims = {m: algo.get_module(m).observation_space.shape[0] for m in SPREAD_AGENTS}
        assert dims == {"agent_0": 23, "agent_1": 33, "agent_2": 23}
        # The delays reached the env runners that sampled (remote ones when num_env_runners=1).
        delays = algo.env_runner_group.foreach_env_runner(
            lambda r: {a: d.action_steps for a, d in r.env.envs[0].unwrapped.delays.items()} if r.env else None,
            local_env_runner=num_env_runners == 0,
        )
        assert {"agent_0": 1.0, "agent_1": 3.0, "agent_2": 0.0} in delays
    finally:
        algo.stop()


def test_heterogeneous_teams_on_remote_runners_with_touches_metric(ray_session):
    """A 0.4 s predator team and an undelayed prey, keyed by policy, with dt = 0.2 s."""
    cfg = (
        PPOConfig()
        .environment("damarl/mpe_tag", env_config={"dt": 0.2})
        .multi_agent(
            policies={"predator", "prey"},
            policy_mapping_fn=lambda aid, *a, **k: "predator" if aid.startswith("adversary") else "prey",
        )
        .env_runners(num_env_runners=1, rollout_fragment_length=50)
        .training(train_batch_size_per_learner=100, minibatch_size=100, num_epochs=1)
        .callbacks(EpisodeMetrics)
    )
    cfg = with_delays(cfg, action_delay_s={"predator": 0.4}, aware={"prey": False})
    algo = cfg.build_algo()
    try:
        result = algo.train()
        result = algo.train()
        assert "touches_per_episode" in result["env_runners"]
        assert algo.get_module("predator").observation_space.shape == (16 + 2 * 5,)
        assert algo.get_module("prey").observation_space.shape == (14,)
    finally:
        algo.stop()


def test_tune_grid_search_over_delays(ray_session, tmp_path):
    from ray import tune

    cfg = with_delays(spread_ppo(0).env_runners(num_envs_per_env_runner=1), action_delay=tune.grid_search([0, 2]))
    results = tune.Tuner(
        "PPO",
        param_space=cfg,
        run_config=tune.RunConfig(stop={"training_iteration": 1}, storage_path=str(tmp_path), verbose=0),
    ).fit()
    assert not results.errors
    ks = sorted(r.config["env_config"]["delays"]["action_delay"] for r in results)
    assert ks == [0, 2]


def test_env_config_changes_after_with_delays_take_effect():
    """RLlib's environment(env_config=...) merges; with_delays keeps the user's later changes."""
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    from rllib_damarl.integration.env_config import DelayedEnvConfig

    config = with_delays(
        PPOConfig()
        .environment("damarl/mpe_spread", env_config={"N": 2, "max_cycles": 25})
        .multi_agent(policies={"p"}, policy_mapping_fn=lambda aid, *a, **kw: "p")
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1),
        action_delay=1,
    )
    config.environment(env_config={"max_cycles": 10})
    spec = DelayedEnvConfig.of(config)
    assert spec.env == "damarl/mpe_spread" and spec.env_config == {"N": 2, "max_cycles": 10}
    runner = MultiAgentEnvRunner(config=config)
    try:
        episodes = runner.sample(num_episodes=2, random_actions=True)
    finally:
        runner.stop()
    assert [len(e) for e in episodes] == [10, 10]
    assert (
        len(next(iter(episodes[0].agent_episodes.values())).get_observations(0)) == 12 + 5
    )  # N=2: 12 raw, still delay-aware
