"""Non-Box observations (Dict, Discrete, ...) are flattened as RLlib's FlattenObservations does
them, for delay-aware and -unaware agents alike, so ``with_delays`` and DAMA-DDPG take them; spaces
without a fixed-size flat form fail in ``with_delays``, in the driver."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rllib_damarl import PendingActions, with_delays
from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig, JointEnvRunner
from tests.probe_env import ProbeEnv

KINDS = {"a": ("box", 2), "b": ("discrete", 3)}


class MixedObservationsEnv(ProbeEnv):
    """ProbeEnv whose agent ``a`` observes a Dict (its step as a Discrete, the rest as a Box) and
    agent ``b`` only its step, as a Discrete."""

    def __init__(self, config=None):
        super().__init__({"kinds": KINDS, "horizon": 6, **(config or {})})
        box = self.observation_spaces["a"]
        self.observation_spaces = {
            "a": gym.spaces.Dict(
                {
                    "rest": gym.spaces.Box(box.low[1:], box.high[1:], dtype=np.float32),
                    "step": gym.spaces.Discrete(self.horizon + 1),
                }
            ),
            "b": gym.spaces.Discrete(self.horizon + 1),
        }

    def _convert(self, obs):
        return {aid: ({"step": int(o[0]), "rest": o[1:]} if aid == "a" else int(o[0])) for aid, o in obs.items()}

    def reset(self, *, seed=None, options=None):
        obs, infos = super().reset(seed=seed, options=options)
        return self._convert(obs), infos

    def step(self, action_dict):
        obs, *rest = super().step(action_dict)
        return (self._convert(obs), *rest)


def test_pending_actions_flattens_dict_and_discrete_observations():
    env = MixedObservationsEnv()
    conn = PendingActions(
        gym.spaces.Dict(env.observation_spaces), gym.spaces.Dict(env.action_spaces), action_delay={"a": 1, "b": 0}
    )
    spaces = conn.observation_space.spaces
    # a: Box(2) rest + one-hot step (7) + one pending Box(2) action; b: one-hot step only (undelayed)
    assert spaces["a"].shape == (2 + 7 + 2,) and spaces["b"].shape == (7,)
    assert conn.augmented_agents == {"a": 1}
    x = conn.augment_from_info(
        "a",
        {"step": 3, "rest": np.array([0.5, -0.5], np.float32)},
        {"pending_actions": (np.array([0.25, 0.75], np.float32),)},
        at_reset=False,
    )
    np.testing.assert_array_equal(x, [0.5, -0.5, 0, 0, 0, 1, 0, 0, 0, 0.25, 0.75])
    np.testing.assert_array_equal(conn.augment_from_info("b", 2, {}, at_reset=False), np.eye(7)[2])


def test_an_observation_space_without_a_flat_form_fails_in_with_delays():
    class SequenceObsEnv(ProbeEnv):
        def __init__(self, config=None):
            super().__init__(config)
            self.observation_spaces["b"] = gym.spaces.Sequence(gym.spaces.Discrete(3))

    config = (
        DAMADDPGConfig()
        .environment(SequenceObsEnv, env_config={"kinds": KINDS})
        .multi_agent(policies={"a", "b"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )
    with pytest.raises(
        ValueError,
        match=r"agent 'b': its observation space Sequence\(Discrete\(3\).*has no fixed-size "
        r"flat form",
    ):
        with_delays(config, action_delay=1, aware={"b": False})


def mixed_game(runner_cls, num_env_runners: int) -> DAMADDPGConfig:
    config = (
        DAMADDPGConfig()
        .environment(MixedObservationsEnv)
        .multi_agent(policies={"a", "b"}, policy_mapping_fn=lambda aid, *a, **k: aid)
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=2,
            rollout_fragment_length=6,
            env_runner_cls=runner_cls,
        )
        .training(train_batch_size_per_learner=16, num_steps_sampled_before_learning_starts=12, env_steps_per_update=6)
        .reporting(min_sample_timesteps_per_iteration=24)
        .debugging(seed=1)
    )
    return with_delays(config, action_delay={"a": 2, "b": 1}, aware={"a": True, "b": False})


@pytest.mark.ray
@pytest.mark.parametrize("path", ["lean, remote runner", "standard, local runner"])
def test_dama_ddpg_trains_and_evaluates_with_dict_and_discrete_observations(ray_session, tmp_path, path):
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    from rllib_damarl.analysis.evaluation import evaluate

    runner_cls, remote = (JointEnvRunner, 1) if path.startswith("lean") else (MultiAgentEnvRunner, 0)
    algo = mixed_game(runner_cls, remote).build_algo()
    try:
        for _ in range(2):
            result = algo.train()
        assert result["num_joint_updates_lifetime"] > 0
        widths = {pid: algo.get_module(pid).observation_space.shape for pid in ("a", "b")}
        assert widths == {"a": (2 + 7 + 2 * 2,), "b": (7,)}  # a: aware of its 2 pending actions; b: flattened only
        checkpoint = algo.save_to_path(str(tmp_path / "ckpt"))
    finally:
        algo.stop()
    summary = evaluate(checkpoint, episodes=2)
    assert summary["episodes"] == 2 and np.isfinite(summary["team_return"]["mean"])
