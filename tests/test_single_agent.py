"""Single-agent envs: ``with_delays`` on a single-agent RLlib config (SAC, PPO) delays the env and
augments single-agent episodes exactly as in the multi-agent world; on a multi-agent config
(DAMA-DDPG) a single-agent env is a one-agent game."""

from __future__ import annotations

import numpy as np
import pytest

from rllib_damarl import with_delays
from rllib_damarl.delays.keys import AGENT
from rllib_damarl.integration.env_config import DELAYED_SINGLE_ENV, DelayedEnvConfig
from rllib_damarl.integration.env_factory import make_delayed_single_env


def test_the_single_agent_world_executes_the_action_chosen_k_steps_earlier():
    from ray.rllib.algorithms.ppo import PPOConfig

    config = with_delays(PPOConfig().environment("Pendulum-v1"), action_delay=2)
    assert config.env == DELAYED_SINGLE_ENV and DelayedEnvConfig.of(config).env == "Pendulum-v1"
    env = make_delayed_single_env(config.env_config)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3,) and len(info["pending_actions"]) == 2
    chosen = [np.array([v], np.float32) for v in (0.5, -1.0, 1.5, 2.0)]
    for t, u in enumerate(chosen):
        obs, reward, terminated, truncated, info = env.step(u)
        want = np.zeros(1, np.float32) if t < 2 else chosen[t - 2]  # the initial no-op, then u_{t-2}
        np.testing.assert_array_equal(info["executed_action"], want)
        pending = ([np.zeros(1, np.float32)] * 2 + chosen[: t + 1])[-2:]  # the last 2 chosen, oldest first
        np.testing.assert_array_equal(np.concatenate(info["pending_actions"]), np.concatenate(pending))
    assert not (terminated or truncated)


@pytest.mark.ray
def test_sac_trains_on_a_delayed_single_agent_env_with_augmented_episodes(ray_session):
    from ray.rllib.algorithms.sac import SACConfig

    config = with_delays(
        SACConfig()
        .environment("Pendulum-v1")
        .env_runners(num_env_runners=0, rollout_fragment_length=50)
        .training(num_steps_sampled_before_learning_starts=100, train_batch_size_per_learner=32)
        .reporting(min_sample_timesteps_per_iteration=200)
        .debugging(seed=0),
        action_delay=2,
    )
    algo = config.build_algo()
    try:
        result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 200
        assert algo.get_module().observation_space.shape == (3 + 2,)  # o_t and 2 pending 1-d actions
        # force_reset: new episodes. SAC's min_time_s_per_iteration (1 s) lets train() sample more than 200 steps on
        # a fast machine, and RLlib cannot continue the policy's half-done episode with random actions.
        for episode in algo.env_runner.sample(num_timesteps=20, random_actions=True, force_reset=True):
            obs, infos = episode.get_observations(), episode.get_infos()
            for t in range(len(obs)):  # the episode holds x_t = (o_t, pending actions) as the world has them
                np.testing.assert_array_equal(obs[t][3:], np.concatenate(infos[t]["pending_actions"]))
    finally:
        algo.stop()


@pytest.mark.ray
def test_ppo_trains_on_a_remote_runner_with_action_and_observation_delays(ray_session):
    from ray.rllib.algorithms.ppo import PPOConfig

    config = with_delays(
        PPOConfig()
        .environment("CartPole-v1")
        .env_runners(num_env_runners=1)
        .training(train_batch_size_per_learner=256, minibatch_size=64, num_epochs=1),
        action_delay=1,
        observation_delay=1,
    )
    algo = config.build_algo()
    try:
        result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 256
        assert algo.get_module().observation_space.shape == (4 + 2 * 2,)  # 2 pending Discrete(2) actions, one-hot
    finally:
        algo.stop()


@pytest.mark.ray
def test_dama_ddpg_plays_a_single_agent_env_as_a_one_agent_game(ray_session):
    from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig

    config = with_delays(
        DAMADDPGConfig()
        .environment("Pendulum-v1")
        .multi_agent(policies={AGENT}, policy_mapping_fn=lambda aid, *a, **k: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=50)
        .training(
            train_batch_size_per_learner=32, num_steps_sampled_before_learning_starts=100, env_steps_per_update=50
        )
        .reporting(min_sample_timesteps_per_iteration=200),
        action_delay=1,
    )
    algo = config.build_algo()
    try:
        assert algo.train()["num_joint_updates_lifetime"] > 0
        assert algo.get_module(AGENT).observation_space.shape == (3 + 1,)
    finally:
        algo.stop()
