"""DAMA-PPO: the joint value input against the episodes, the actor's input, GAE over central values,
the independent variant against RLlib's PPO, checkpoints, remote env runners, Tune, bad configs,
and a task where the centralized critic provably helps."""

from __future__ import annotations

import copy
import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule
from ray.rllib.connectors.learner import AddOneTsToEpisodesAndTruncate
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode
from ray.rllib.evaluation.postprocessing import Postprocessing

from rllib_damarl import DAMAPPO, DAMAPPOConfig, RandomDelay, with_delays
from rllib_damarl.algorithms.dama_ppo import JOINT_OBS, VARIANTS, DAMAPPOEnvRunner, JointObservations, variant_name
from rllib_damarl.algorithms.dama_ppo.torch.dama_ppo_torch_rl_module import JOINT_CRITIC_ENCODER

AGENTS = ["agent_0", "agent_1", "agent_2"]


def by_agent(aid, *args, **kwargs):
    return aid


def shared(aid, *args, **kwargs):
    return "shared"


def spread(cls=DAMAPPOConfig, *, policies=AGENTS, mapping=by_agent, **training):
    """Navigation (3 agents, 25-step episodes), one local env runner, tiny PPO batches."""
    return (
        cls()
        .environment("damarl/mpe_spread", env_config={"N": 3, "max_cycles": 25})
        .multi_agent(policies=list(policies), policy_mapping_fn=mapping)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=50)
        .training(train_batch_size_per_learner=100, minibatch_size=50, num_epochs=2, **training)
        .debugging(seed=0)
    )


def learner_of(algo):
    return algo.learner_group._learner


def run_learner_connector(algo, episodes):
    learner = learner_of(algo)
    return learner._learner_connector(
        rl_module=learner.module, batch={}, episodes=copy.deepcopy(episodes), shared_data={}, metrics=learner.metrics
    )


def joint_rows_by_hand(episode: MultiAgentEpisode, agent: str) -> np.ndarray:
    """On MPE every agent observes at every env step: the rows of ``agent`` are env steps
    0..len(episode) (the last one the bootstrap row), each [own obs, the others' in game order, 1, 1]."""
    others = [a for a in AGENTS if a != agent]
    rows = []
    for t in range(len(episode) + 1):
        obs = episode.get_observations(t, env_steps=True)
        assert set(obs) == set(AGENTS)
        rows.append(np.concatenate([obs[agent], *(obs[a] for a in others), np.ones(len(others))]))
    return np.asarray(rows, np.float32)


def module_weights(algo) -> dict:
    learner = learner_of(algo)
    return {
        mid: {k: v.detach().clone() for k, v in learner.module[mid].state_dict().items()}
        for mid in learner.module.keys()
    }


def same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        a[m].keys() == b[m].keys() and all(torch.equal(a[m][k], b[m][k]) for k in a[m]) for m in a
    )


# -- the variants and bad configurations (no Ray) ------------------------------------------------


def test_the_four_variants_are_per_policy_switches():
    assert VARIANTS == {
        "DAMA-PPO": (True, True),
        "MA-PPO": (True, False),
        "DA-PPO": (False, True),
        "PPO": (False, False),
    }
    assert variant_name(True, False) == "MA-PPO" and variant_name(False, True) == "DA-PPO"
    assert DAMAPPOConfig().centralized_critic is True


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: c.training(centralized_critic="yes"), "centralized_critic must be True or False"),
        (
            lambda c: c.rl_module(
                algorithm_config_overrides_per_module={"agent_1": DAMAPPOConfig.overrides(centralized_critic=1)}
            ),
            "policy 'agent_1': centralized_critic must be True or False",
        ),
        (
            lambda c: c.rl_module(
                algorithm_config_overrides_per_module={"ghost": DAMAPPOConfig.overrides(centralized_critic=False)}
            ),
            "names unknown policies ['ghost']",
        ),
        (lambda c: c.rl_module(model_config={"vf_share_layers": True}), "vf_share_layers must be False"),
        (lambda c: c.rl_module(model_config={"use_lstm": True}), "feed-forward models only"),
        (lambda c: c.training(use_critic=False), "needs use_critic=True"),
        (
            lambda c: c.learners(add_default_connectors_to_learner_pipeline=False),
            "add_default_connectors_to_learner_pipeline=True",
        ),
        (lambda c: c.multi_agent(policies=["agent_0", "agent_1"]), "maps agent 'agent_2' to 'agent_2'"),
        (
            lambda c: c.multi_agent(policy_mapping_fn=lambda aid, episode, **kw: episode.module_for(aid)),
            "policy_mapping_fn failed for agent 'agent_0' with episode=None",
        ),
        (lambda c: c.training(store_envs_in_checkpoints="yes"), "store_envs_in_checkpoints must be True or False"),
        (
            lambda c: c.training(store_envs_in_checkpoints=True).env_runners(env_runner_cls=MultiAgentEnvRunner),
            "store_envs_in_checkpoints needs DAMAPPOEnvRunner",
        ),
    ],
    ids=[
        "switch",
        "override",
        "unknown-policy",
        "vf-share-layers",
        "lstm",
        "no-critic",
        "no-default-pieces",
        "mapping",
        "mapping-needs-the-episode",
        "store-envs-switch",
        "store-envs-runner",
    ],
)
def test_configurations_that_cannot_work_are_refused(change, message):
    config = change(spread())
    with pytest.raises(ValueError) as e:
        config.validate()
    assert message in str(e.value)


def test_a_centralized_critic_needs_a_multi_agent_config():
    with pytest.raises(ValueError, match="needs a multi-agent config"):
        DAMAPPOConfig().environment("CartPole-v1").validate()
    DAMAPPOConfig().environment("CartPole-v1").training(centralized_critic=False).validate()  # RLlib's PPO


def test_settings_that_work_are_accepted():
    spread().validate()
    spread(centralized_critic=False).rl_module(model_config={"vf_share_layers": True}).validate()  # RLlib's PPO
    spread(policies=["shared"], mapping=shared).validate()
    spread().rl_module(
        algorithm_config_overrides_per_module={"agent_2": DAMAPPOConfig.overrides(centralized_critic=False)}
    ).validate()


def test_multi_agent_sampling_converts_each_episode_to_numpy_once_with_rllibs_episodes(monkeypatch):
    config = spread().env_runners(num_envs_per_env_runner=4).training(train_batch_size_per_learner=200)
    config.validate()
    assert config.env_runner_cls is DAMAPPOEnvRunner
    ours = spread().env_runners(env_runner_cls=MultiAgentEnvRunner)
    ours.validate()
    assert ours.env_runner_cls is MultiAgentEnvRunner  # a user's choice stands
    single = DAMAPPOConfig().environment("CartPole-v1").training(centralized_critic=False)
    single.validate()
    assert single.env_runner_cls is None  # RLlib picks its single-agent runner

    conversions = []
    to_numpy = MultiAgentEpisode.to_numpy
    monkeypatch.setattr(MultiAgentEpisode, "to_numpy", lambda self: conversions.append(self.id_) or to_numpy(self))

    def sample(cls):
        torch.manual_seed(0)
        runner = cls(config=config)
        try:
            conversions.clear()
            episodes = runner.sample(num_timesteps=200)  # 4 envs x 50 steps: 8 finished episodes
            return episodes, len(conversions), len(set(conversions))
        finally:
            runner.stop()

    rllibs, rllib_calls, rllib_converted = sample(MultiAgentEnvRunner)
    episodes, calls, converted = sample(DAMAPPOEnvRunner)
    assert calls == converted == len(episodes) == rllib_converted == 8
    assert rllib_calls > 4 * calls  # RLlib's converts the finished ones again at every later step
    assert all(e.is_numpy for e in episodes)
    assert [len(e) for e in episodes] == [len(e) for e in rllibs]
    for ours_, theirs in zip(episodes, rllibs):
        for aid in AGENTS:
            for get in ("get_observations", "get_actions", "get_rewards"):
                a = getattr(ours_, get)(indices=slice(None), agent_ids=aid)[aid]
                b = getattr(theirs, get)(indices=slice(None), agent_ids=aid)[aid]
                assert np.array_equal(a, b), (get, aid)


def test_the_tuned_example_is_a_damappo_grid_over_the_variants():
    from rllib_damarl.tune import experiment_file as ef

    ((name, exp),) = ef.load("dama_ppo_navigation").items()
    config = ef.build_config(name, exp)
    assert isinstance(config, DAMAPPOConfig) and config.env == "damarl/delayed"
    assert config.centralized_critic == {"grid_search": [True, False]}
    assert config.env_config["aware"] == {"grid_search": [True, False]}
    assert config.model_config["fcnet_hiddens"] == [64, 64] and config.vf_clip_param == 10000.0
    assert config.model_config["free_log_std"] is True and config.entropy_coeff == 0.0


# -- the joint value input -------------------------------------------------------------------


def turn_based_episode() -> tuple[MultiAgentEpisode, dict, dict]:
    """Agent "a" (2-wide obs) is there from the start; "b" (3-wide) enters at env step 1; at step 2
    only b observes (a's action is still pending); at step 3 both observe and the chunk is cut."""
    ep = MultiAgentEpisode(agent_to_module_mapping_fn=lambda aid, episode: "p" + aid)
    A = {t: np.full(2, 10.0 + t, np.float32) for t in range(4)}
    B = {t: np.full(3, 20.0 + t, np.float32) for t in range(4)}
    ep.add_env_reset(observations={"a": A[0]})
    ep.add_env_step(observations={"a": A[1], "b": B[1]}, actions={"a": 0}, rewards={"a": 0.0})
    ep.add_env_step(observations={"b": B[2]}, actions={"a": 1, "b": 0}, rewards={"a": 0.0, "b": 0.0})
    ep.add_env_step(
        observations={"a": A[3], "b": B[3]},
        actions={"b": 1},
        rewards={"a": 1.0, "b": 1.0},
        truncateds={"__all__": True},
    )
    return ep.to_numpy(), A, B


def test_agents_without_an_observation_at_a_step_contribute_zeros_and_a_zero_flag():
    ep, A, B = turn_based_episode()
    episodes = [ep]
    AddOneTsToEpisodesAndTruncate()(rl_module=None, batch={}, episodes=episodes, shared_data={})
    piece = JointObservations(layout=[("a", "pa", 2), ("b", "pb", 3)], centralized={"pa", "pb"})
    batch = piece(rl_module=None, batch={}, episodes=episodes)
    rows = {aid: np.asarray(v) for (_, aid, _), v in batch[JOINT_OBS].items()}
    zeros2, zeros3 = np.zeros(2), np.zeros(3)
    # a's rows: env steps 0, 1 and 3 (its bootstrap row: its last observation, at step 3)
    expected_a = [
        np.concatenate([A[0], zeros3, [0.0]]),  # b had not entered yet
        np.concatenate([A[1], B[1], [1.0]]),
        np.concatenate([A[3], B[3], [1.0]]),
    ]
    # b's rows: env steps 1, 2 and 3
    expected_b = [
        np.concatenate([B[1], A[1], [1.0]]),
        np.concatenate([B[2], zeros2, [0.0]]),  # a had no observation at step 2
        np.concatenate([B[3], A[3], [1.0]]),
    ]
    np.testing.assert_array_equal(rows["a"], np.asarray(expected_a, np.float32))
    np.testing.assert_array_equal(rows["b"], np.asarray(expected_b, np.float32))


@pytest.mark.ray
def test_the_central_value_input_rows_are_the_joint_observations_of_that_env_step(ray_session):
    algo = with_delays(spread(), action_delay={"agent_0": 2, "agent_1": 1}).build_algo()
    try:
        episodes = algo.env_runner.sample(num_timesteps=60)  # two whole episodes and a 10-step chunk
        assert [len(e) for e in episodes] == [25, 25, 10]
        batch = run_learner_connector(algo, episodes)
        widths = {a: algo.get_module(a).observation_space.shape[0] for a in AGENTS}
        assert widths == {"agent_0": 28, "agent_1": 23, "agent_2": 18}  # 18 + k * 5
        for agent in AGENTS:
            expected = np.concatenate([joint_rows_by_hand(e, agent) for e in episodes])
            got = batch[agent][JOINT_OBS].numpy()
            assert got.shape == (25 + 1 + 25 + 1 + 10 + 1, sum(widths.values()) + 2)
            np.testing.assert_array_equal(got, expected)
            # The actor's column is the agent's own observation, row for row.
            np.testing.assert_array_equal(batch[agent][Columns.OBS].numpy(), expected[:, : widths[agent]])
    finally:
        algo.stop()


@pytest.mark.ray
def test_a_shared_policy_values_each_row_with_its_own_agent_first(ray_session):
    algo = with_delays(spread(policies=["shared"], mapping=shared), action_delay=1).build_algo()
    try:
        episodes = algo.env_runner.sample(num_timesteps=25)
        batch = run_learner_connector(algo, episodes)
        # The rows of the shared module, agent by agent in the order RLlib batches them.
        order = [(e, aid) for e in episodes for aid in e.agent_ids]
        expected = np.concatenate([joint_rows_by_hand(e, aid) for e, aid in order])
        np.testing.assert_array_equal(batch["shared"][JOINT_OBS].numpy(), expected)
        # Own agent first: each row starts with the actor's own observation.
        w = algo.get_module("shared").observation_space.shape[0]
        got = batch["shared"]
        np.testing.assert_array_equal(got[JOINT_OBS].numpy()[:, :w], got[Columns.OBS].numpy())
    finally:
        algo.stop()


@pytest.mark.ray
def test_the_actor_never_sees_another_agents_data(ray_session):
    algo = with_delays(spread(), action_delay=1).build_algo()
    try:
        episodes = algo.env_runner.sample(num_timesteps=25)
        batch = run_learner_connector(algo, episodes)
        learner = learner_of(algo)
        for agent in AGENTS:
            module = learner.module[agent]
            w = module.observation_space.shape[0]
            first = next(m for m in module.encoder.actor_encoder.modules() if isinstance(m, torch.nn.Linear))
            assert first.in_features == w  # the actor's encoder takes x_i only
            assert module.encoder.critic_encoder is None  # no critic on the own observation
            b = {k: v for k, v in batch[agent].items()}
            scrambled = dict(b, **{JOINT_OBS: b[JOINT_OBS].clone()})
            scrambled[JOINT_OBS][:, w:] = torch.randn_like(scrambled[JOINT_OBS][:, w:])
            with torch.no_grad():
                out, out_scrambled = module.forward_train(b), module.forward_train(scrambled)
                assert torch.equal(out[Columns.ACTION_DIST_INPUTS], out_scrambled[Columns.ACTION_DIST_INPUTS])
                assert not torch.equal(module.compute_values(b), module.compute_values(scrambled))  # the critic does
            # On the env runner: the actor only, as RLlib's PPO, with the learner's weights.
            runner_module = algo.env_runner.module[agent]
            assert runner_module.inference_only and not hasattr(runner_module, JOINT_CRITIC_ENCODER)
            assert not hasattr(runner_module, "vf")
            for k, v in runner_module.state_dict().items():
                assert torch.equal(v, module.state_dict()[k]), k
    finally:
        algo.stop()


@pytest.mark.ray
def test_gae_runs_on_the_central_values(ray_session):
    gamma, lam = 0.9, 0.8
    algo = with_delays(spread(gamma=gamma, lambda_=lam), action_delay=1).build_algo()
    try:
        (chunk,) = algo.env_runner.sample(num_timesteps=4)  # a 4-step chunk: cut, not done
        assert len(chunk) == 4 and not chunk.is_done
        batch = run_learner_connector(algo, [chunk])
        module = learner_of(algo).module["agent_1"]
        rows = joint_rows_by_hand(chunk, "agent_1")  # env steps 0..4; row 4 is the bootstrap row
        with torch.no_grad():
            v = module.compute_values({JOINT_OBS: torch.from_numpy(rows)}).numpy().astype(np.float64)
        r = np.asarray(chunk.agent_episodes["agent_1"].get_rewards(slice(0, 4)), np.float64)
        # By hand: delta_t = r_t + gamma V_{t+1} - V_t (V_4 bootstraps the cut chunk),
        # A_t = sum_k (gamma lambda)^k delta_{t+k}, value target = A_t + V_t.
        delta = [r[t] + gamma * v[t + 1] - v[t] for t in range(4)]
        adv = [sum((gamma * lam) ** k * delta[t + k] for k in range(4 - t)) for t in range(4)]
        targets = np.asarray([adv[t] + v[t] for t in range(4)])
        got = batch["agent_1"]
        np.testing.assert_allclose(got[Postprocessing.VALUE_TARGETS].numpy()[:4], targets, rtol=1e-5, atol=1e-5)
        assert got[Columns.LOSS_MASK].tolist() == [True] * 4 + [False]
        # RLlib standardizes the advantages: an increasing affine map of the hand-computed ones.
        slope, intercept = np.polyfit(adv, got[Postprocessing.ADVANTAGES].numpy()[:4], 1)
        np.testing.assert_allclose(
            got[Postprocessing.ADVANTAGES].numpy()[:4], slope * np.asarray(adv) + intercept, atol=1e-4
        )
        assert slope > 0
    finally:
        algo.stop()


# -- RLlib's PPO, checkpoints, remote runners, Tune -----------------------------------------------


@pytest.mark.ray
def test_the_independent_variant_is_rllibs_ppo_bit_for_bit(ray_session):
    def train(config):
        algo = with_delays(config, action_delay=1).build_algo()
        try:
            initial = module_weights(algo)
            results = [algo.train() for _ in range(2)]
            assert not same_weights(initial, module_weights(algo))  # (it trained)
            return module_weights(algo), results[-1]["learners"]["agent_0"]["vf_loss"], type(algo)
        finally:
            algo.stop()

    ppo, ppo_loss, ppo_cls = train(spread(PPOConfig))
    da, da_loss, da_cls = train(spread(centralized_critic=False))
    assert ppo_cls.__name__ == "PPO" and da_cls is DAMAPPO
    assert same_weights(ppo, da) and ppo_loss == da_loss


@pytest.mark.ray
def test_the_centralized_variant_starts_from_rllib_ppos_actor(ray_session):
    """For the same seed DAMA-PPO's actor starts where RLlib's PPO's (and DA-PPO's) does: the variants'
    learning curves are paired at their start."""
    starts = []
    for config in (spread(PPOConfig), spread()):
        algo = with_delays(config, action_delay=1).build_algo()
        try:
            weights = module_weights(algo)
            starts.append(
                {
                    m: {k: v for k, v in w.items() if k.startswith(("encoder.actor_encoder", "pi."))}
                    for m, w in weights.items()
                }
            )
        finally:
            algo.stop()
    assert all(starts[1][m] for m in AGENTS) and same_weights(*starts)


@pytest.mark.ray
def test_a_checkpoint_restores_and_continues_with_evaluation(ray_session, tmp_path):
    config = with_delays(
        spread().evaluation(evaluation_interval=1, evaluation_duration=2, evaluation_duration_unit="episodes"),
        action_delay={"agent_0": 2, "agent_2": 1},
    )
    algo = config.build_algo()
    try:
        result = algo.train()
        assert "evaluation" in result and np.isfinite(result["evaluation"]["env_runners"]["episode_return_mean"])
        algo.save_to_path(str(tmp_path / "ckpt"))
        saved = module_weights(algo)
    finally:
        algo.stop()
    restored = DAMAPPO.from_checkpoint(str(tmp_path / "ckpt"))
    try:
        assert same_weights(saved, module_weights(restored))
        assert any(JOINT_CRITIC_ENCODER in k for k in saved["agent_0"])
        result = restored.train()
        assert result["training_iteration"] == 2
        assert all(np.isfinite(result["learners"][a]["vf_loss"]) for a in AGENTS)
        assert not same_weights(saved, module_weights(restored))
    finally:
        restored.stop()


RUN = """
import pickle, sys, torch
torch.set_num_threads(1)
import ray
from rllib_damarl.integration.local_ray import start_local_ray
start_local_ray(2, log_to_driver=False)  # a remote env runner and a remote evaluation runner
from rllib_damarl import DAMAPPO
from tests.test_dama_ppo import curve_and_weights, mid_episode_spread
mode, ckpt, out = sys.argv[1:4]
if mode == "first":  # 3 iterations, save, 3 more
    algo = mid_episode_spread(int(sys.argv[4])).build_algo()
    curve_and_weights(algo, 3)
    mid = algo.env_runner_group.foreach_env_runner(
        lambda r: [e.env_t for e in r._ongoing_episodes] if r.env is not None else [],
        local_env_runner=not int(sys.argv[4]),
    )
    algo.save_to_path(ckpt)
else:  # restored: 3 more
    algo, mid = DAMAPPO.from_checkpoint(ckpt), None
pickle.dump({**curve_and_weights(algo, 3), "env_t": mid}, open(out, "wb"))
algo.stop()
ray.shutdown()
"""


def mid_episode_spread(remote_runners: int) -> DAMAPPOConfig:
    """Navigation with random delays (per step for agent_0, per episode for agent_1) and evaluations
    by timesteps, exploring (RLlib's default; the eval envs, with their episodes on this local
    evaluation runner, go on from one evaluation to the next: RLlib reseeds them only by episodes), on
    2 envs with 35-step fragments of 25-step episodes: every iteration ends mid-episode; a lambda as
    policy mapping (the episodes hold it), the adaptive KL coefficient (RLlib's default use_kl_loss)
    and a scheduled entropy coefficient."""
    config = (
        spread(store_envs_in_checkpoints=True, entropy_coeff=[[0, 0.01], [300, 0.001]])
        .multi_agent(policies=AGENTS, policy_mapping_fn=lambda aid, *args, **kwargs: aid)
        .env_runners(num_env_runners=remote_runners, num_envs_per_env_runner=2, rollout_fragment_length=35)
        .training(train_batch_size_per_learner=70, minibatch_size=35, num_epochs=2)
        .evaluation(
            evaluation_interval=2,
            evaluation_duration=60,
            evaluation_duration_unit="timesteps",
            evaluation_num_env_runners=remote_runners,
        )
    )
    return with_delays(
        config,
        action_delay={
            "agent_0": RandomDelay(0, 2, per="step"),
            "agent_1": RandomDelay(1, 3, per="episode"),
            "agent_2": 1,
        },
    )


def curve_and_weights(algo, n: int) -> dict:
    """``n`` more iterations: each one's training return and env steps (and evaluation return), then
    every learner weight."""
    curve = []
    for _ in range(n):
        result = algo.train()
        runners = result["env_runners"]
        curve.append(
            (
                runners["num_env_steps_sampled_lifetime"],
                runners.get("episode_return_mean"),
                result.get("evaluation", {}).get("env_runners", {}).get("episode_return_mean"),
            )
        )
    return {
        "curve": curve,
        "weights": {m: {k: v.numpy() for k, v in w.items()} for m, w in module_weights(algo).items()},
    }


@pytest.mark.ray
@pytest.mark.parametrize("remote_runners", [0, 1], ids=["local-runner", "remote-runner"])
def test_store_envs_in_checkpoints_continues_mid_episode_bit_for_bit_in_a_new_process(tmp_path, remote_runners):
    """Saved mid-episode (random resets and delays), a run restored in a new process samples the same
    steps, reports the same training and evaluation returns and trains the same weights as the run
    that went on. Both processes hash strings alike (PYTHONHASHSEED): RLlib's MultiAgentEpisode
    iterates sets of agent ids, so its sampling and minibatch order follow the hash seed."""
    import os
    import pickle
    import subprocess
    import sys
    from pathlib import Path

    def run(*args: str) -> dict:
        proc = subprocess.run(
            [sys.executable, "-c", RUN, *args],
            cwd=Path(__file__).resolve().parents[1],
            env={**os.environ, "PYTHONHASHSEED": "7"},
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        return pickle.loads(Path(args[2]).read_bytes())

    ckpt = str(tmp_path / "ckpt")
    uninterrupted = run("first", ckpt, str(tmp_path / "first.pkl"), str(remote_runners))
    assert any(0 < t < 25 for ts in uninterrupted["env_t"] for t in ts), f"not mid-episode: {uninterrupted['env_t']}"
    resumed = run("continue", ckpt, str(tmp_path / "continued.pkl"))
    assert resumed["curve"] == uninterrupted["curve"]
    assert any(ev is not None for _, _, ev in uninterrupted["curve"]), uninterrupted["curve"]
    for m, w in uninterrupted["weights"].items():
        for k, v in w.items():
            np.testing.assert_array_equal(resumed["weights"][m][k], v, err_msg=f"{m}/{k}")


@pytest.mark.ray
def test_without_store_envs_a_restored_run_starts_new_episodes(ray_session, tmp_path):
    from rllib_damarl.algorithms.dama_ppo import (
        COMPONENT_ENV_RUNNER_ENVS,
        COMPONENT_EVAL_ENV_RUNNER_ENVS,
        COMPONENT_LEARNER_RNG,
    )

    sampling = [COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS, COMPONENT_LEARNER_RNG]
    algo = mid_episode_spread(0).build_algo()
    try:
        algo.train()
        assert set(sampling) <= set(algo.get_state(not_components=["learner_group"]))
        lean = algo.get_state(not_components=sampling)
        assert not set(sampling) & set(lean)
        algo.save_to_path(str(tmp_path / "ckpt"), state=lean)
    finally:
        algo.stop()
    restored = DAMAPPO.from_checkpoint(str(tmp_path / "ckpt"))
    try:
        assert restored.env_runner._needs_initial_reset  # new envs: the next sample resets them
        assert restored.train()["training_iteration"] == 2
    finally:
        restored.stop()


@pytest.mark.ray
def test_trains_on_a_remote_env_runner_with_per_policy_delays(ray_session):
    config = with_delays(
        spread().env_runners(num_env_runners=1),
        action_delay={"agent_0": 2, "agent_1": 1, "agent_2": 1},
        aware={"agent_1": False},  # DAMA-PPO beside an MA-PPO policy
    )
    algo = config.build_algo()
    try:
        result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled"] >= 100
        assert all(np.isfinite(result["learners"][a]["vf_loss"]) for a in AGENTS)
        dims = {a: algo.get_module(a).observation_space.shape[0] for a in AGENTS}
        assert dims == {"agent_0": 28, "agent_1": 18, "agent_2": 23}
        # The joint input is every agent's augmented observation plus two presence flags.
        assert learner_of(algo).module["agent_1"].model_config["joint_obs_dim"] == 28 + 18 + 23 + 2
    finally:
        algo.stop()


@pytest.mark.ray
def test_random_per_step_delays_observation_delays_and_observe_delay(ray_session):
    config = with_delays(
        spread(),
        action_delay={"agent_0": RandomDelay(0, 2, per="step"), "agent_1": 1},
        observation_delay={"agent_2": 1},
        observe_delay={"agent_0": True},
    )
    algo = config.build_algo()
    try:
        episodes = algo.env_runner.sample(num_timesteps=25)
        batch = run_learner_connector(algo, episodes)
        for agent in AGENTS:  # the joint rows are still the joint observations of each env step
            expected = np.concatenate([joint_rows_by_hand(e, agent) for e in episodes])
            np.testing.assert_array_equal(batch[agent][JOINT_OBS].numpy(), expected)
        result = algo.train()
        assert all(np.isfinite(result["learners"][a]["vf_loss"]) for a in AGENTS)
        # agent_0 sees 2 pending actions and their delays: 18 + 2 * 5 + 2
        assert algo.get_module("agent_0").observation_space.shape == (30,)
    finally:
        algo.stop()


def predator_or_prey(aid, *args, **kwargs):
    return "predator" if aid.startswith("adversary") else "prey"


@pytest.mark.ray
def test_mixed_variants_in_one_run_dama_ppo_predators_and_a_da_ppo_prey(ray_session):
    config = (
        DAMAPPOConfig()
        .environment("damarl/mpe_tag", env_config={"dt": 0.2})
        .multi_agent(policies=["predator", "prey"], policy_mapping_fn=predator_or_prey)
        .rl_module(algorithm_config_overrides_per_module={"prey": DAMAPPOConfig.overrides(centralized_critic=False)})
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=50)
        .training(train_batch_size_per_learner=100, minibatch_size=50, num_epochs=1)
        .debugging(seed=0)
    )
    algo = with_delays(config, action_delay_s={"predator": 0.4}).build_algo()
    try:
        result = algo.train()
        assert all(np.isfinite(result["learners"][p]["vf_loss"]) for p in ("predator", "prey"))
        learner = learner_of(algo)
        predator, prey = learner.module["predator"], learner.module["prey"]
        widths = {p: algo.get_module(p).observation_space.shape[0] for p in ("predator", "prey")}
        assert widths == {"predator": 16 + 2 * 5, "prey": 14}
        # Three predators (one shared policy) and the prey: every agent's observation, three flags.
        assert predator.model_config["joint_obs_dim"] == 3 * widths["predator"] + widths["prey"] + 3
        assert hasattr(predator, JOINT_CRITIC_ENCODER) and not hasattr(prey, JOINT_CRITIC_ENCODER)
        assert prey.encoder.critic_encoder is not None  # the prey's value function is RLlib PPO's
        (piece,) = [c for c in learner._learner_connector.connectors if isinstance(c, JointObservations)]
        assert piece.centralized == {"predator"}
    finally:
        algo.stop()


@pytest.mark.ray
def test_crossplay_plays_dama_ppo_predators_against_dama_ddpg_prey(ray_session, tmp_path):
    """`damarl crossplay` over a DAMA-PPO and a DAMA-DDPG checkpoint of one task (predator-prey, the
    predators delayed 0.4 s): each run's predators against each run's prey, touches per episode."""
    from rllib_damarl import DAMADDPGConfig, cli

    ppo = (
        DAMAPPOConfig()
        .environment("damarl/mpe_tag", env_config={"dt": 0.2})
        .multi_agent(policies=["predator", "prey"], policy_mapping_fn=predator_or_prey)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=50)
        .training(train_batch_size_per_learner=100, minibatch_size=50, num_epochs=1)
        .debugging(seed=0)
    )
    ddpg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_tag", env_config={"dt": 0.2})
        .multi_agent(policies=["predator", "prey"], policy_mapping_fn=predator_or_prey)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=25)
        .training(train_batch_size_per_learner=32, num_steps_sampled_before_learning_starts=25)
        .reporting(min_sample_timesteps_per_iteration=50)
        .debugging(seed=0)
    )
    checkpoints = []
    for name, config in (("ppo", ppo), ("ddpg", ddpg)):
        algo = with_delays(config, action_delay_s={"predator": 0.4}).build_algo()
        try:
            algo.train()
            checkpoints.append(algo.save_to_path(str(tmp_path / name)))
        finally:
            algo.stop()
    out = tmp_path / "crossplay"
    assert cli.main(["crossplay", *checkpoints, "--episodes", "2", "--out", str(out)]) == 0
    assert (out / "crossplay.md").read_text().startswith("touches_per_episode (mean ± std over 2 greedy episodes)")
    rows = (out / "crossplay.csv").read_text().splitlines()[1:]
    assert [row.split(",")[:2] for row in rows] == [["ppo", "ppo"], ["ppo", "ddpg"], ["ddpg", "ppo"], ["ddpg", "ddpg"]]
    assert all(float(row.split(",")[2]) >= 0 for row in rows)


@pytest.mark.ray
def test_tune_runs_damappo_by_name(ray_session, tmp_path):
    from ray import tune

    results = tune.Tuner(
        "DAMAPPO",
        param_space=with_delays(spread(), action_delay=1),
        run_config=tune.RunConfig(stop={"training_iteration": 1}, storage_path=str(tmp_path), verbose=0),
    ).fit()
    assert not results.errors
    assert results[0].metrics["training_iteration"] == 1


def test_a_centralized_critic_refuses_modules_and_spaces_it_cannot_feed():
    box = gym.spaces.Box(-1.0, 1.0, (18,))
    act = gym.spaces.Box(0.0, 1.0, (5,))
    config = spread().rl_module(rl_module_spec=RLModuleSpec(module_class=DefaultPPOTorchRLModule))
    with pytest.raises(ValueError, match="needs DAMAPPOTorchRLModule"):
        config.get_multi_rl_module_spec(spaces={a: (box, act) for a in AGENTS})
    with pytest.raises(ValueError, match="concatenates flat observations"):
        spread().get_multi_rl_module_spec(spaces={a: (gym.spaces.Discrete(4), act) for a in AGENTS})
    spec = spread().get_multi_rl_module_spec(spaces={a: (box, act) for a in AGENTS})
    assert spec.rl_module_specs["agent_0"].model_config["joint_obs_dim"] == 3 * 18 + 2
    layout = spec.rl_module_specs["agent_2"].model_config["joint_obs_layout"]
    assert layout == [[a, a, 18] for a in AGENTS]
    independent = spread(centralized_critic=False).get_multi_rl_module_spec(spaces={a: (box, act) for a in AGENTS})
    assert "joint_obs_dim" not in independent.rl_module_specs["agent_0"].model_config
    numpy_switch = spread(centralized_critic=np.True_)  # a switch validate() accepts is the switch it says
    numpy_switch.validate()
    assert numpy_switch.centralized_policies() == list(AGENTS)
    spec = numpy_switch.get_multi_rl_module_spec(spaces={a: (box, act) for a in AGENTS})
    assert spec.rl_module_specs["agent_0"].model_config["joint_obs_dim"] == 3 * 18 + 2


# -- where a centralized critic provably helps ------------------------------------------------


class HiddenBits(MultiAgentEnv):
    """Two agents, one-step episodes. Each sees its own random bit b_i and wins 1 for naming it
    (a_i = b_i); both get the team reward [a_0 = b_0] + [a_1 = b_1] + BONUS * s_0 * s_1, with
    s_i = 2 b_i - 1. The bonus depends on the other agent's hidden bit: given b_i alone it is
    +-BONUS with equal odds, so a value function on b_i alone cannot predict it and independent
    PPO's advantages carry noise of std BONUS, which a centralized value function on (b_0, b_1)
    removes. The best policy is the same for both."""

    BONUS = 10.0

    def __init__(self, config=None):
        super().__init__()
        config = config or {}
        self.agents = self.possible_agents = ["a0", "a1"]
        self.observation_spaces = {a: gym.spaces.Box(0.0, 1.0, (1,)) for a in self.agents}
        self.action_spaces = {a: gym.spaces.Discrete(2) for a in self.agents}
        self.rng = np.random.default_rng(config.get("seed", 0) + 1000 * getattr(config, "vector_index", 0))

    def _obs(self):
        return {a: np.array([self.bits[i]], np.float32) for i, a in enumerate(self.agents)}

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.bits = self.rng.integers(0, 2, size=2)
        return self._obs(), {}

    def step(self, actions):
        team = sum(float(actions[a] == self.bits[i]) for i, a in enumerate(self.agents))
        team += self.BONUS * float(np.prod(2 * self.bits - 1))
        done = {a: True for a in self.agents} | {"__all__": True}
        return self._obs(), {a: team for a in self.agents}, done, {"__all__": False}, {}


def hidden_bits(centralized_critic=True, seed=0):
    return (
        DAMAPPOConfig()
        .environment(HiddenBits, env_config={"seed": seed})
        .multi_agent(policies=["a0", "a1"], policy_mapping_fn=by_agent)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=8, rollout_fragment_length=32)
        .training(
            centralized_critic=centralized_critic,
            train_batch_size_per_learner=256,
            minibatch_size=64,
            num_epochs=16,  # the critic fits the bonus within a few iterations; PPO's clip bounds the actor
            lr=5e-3,
            entropy_coeff=0.0,
            vf_clip_param=1e6,  # RLlib clips the squared value error at 10 by default: no value learning here
            use_kl_loss=False,
        )
        .rl_module(model_config={"fcnet_hiddens": [16]})
        .debugging(seed=seed)
    )


def correct_probability(algo) -> float:
    """The policies' mean probability of naming their own bit, over both bits and both agents."""
    probs = []
    for aid in ("a0", "a1"):
        module = learner_of(algo).module[aid]
        with torch.no_grad():
            logits = module.forward_inference({Columns.OBS: torch.tensor([[0.0], [1.0]])})[Columns.ACTION_DIST_INPUTS]
        p = torch.softmax(logits, -1)
        probs += [float(p[0, 0]), float(p[1, 1])]
    return float(np.mean(probs))


@pytest.mark.ray
def test_a_centralized_critic_helps_where_the_reward_depends_on_the_others_hidden_observation(ray_session):
    """Same seed, so the same initial actors (DAMA-PPO's actors start from RLlib PPO's weights), 7
    iterations of 256 episodes. Measured for seeds 0, 1, 2 (2026-12-21): the centralized critic's
    policies name their bit with probability 0.933, 0.957, 0.947; the independent ones 0.650, 0.807,
    0.645 (after 8 iterations: 0.962, 0.971, 0.966 against 0.622, 0.795, 0.689)."""
    learned = {}
    for central in (True, False):
        algo = hidden_bits(central, seed=0).build_algo()
        try:
            for _ in range(7):
                algo.train()
            learned[central] = correct_probability(algo)
        finally:
            algo.stop()
    assert learned[True] > 0.9 and learned[True] > learned[False] + 0.15, learned  # (0.933, 0.650 for seed 0)


@pytest.mark.ray
def test_damarl_evaluate_and_robustness_play_a_dama_ppo_checkpoint(ray_session, tmp_path, capsys):
    """Greedy evaluation plays a DAMA-PPO checkpoint: each policy's deterministic action (its
    Gaussian's mean) scaled to the Box's bounds as its env runners scale it; the same under a test delay."""
    import json

    from rllib_damarl import cli
    from rllib_damarl.analysis import evaluation

    algo = with_delays(spread(), action_delay=1).build_algo()
    try:
        algo.train()
        checkpoint = algo.save_to_path(str(tmp_path / "ckpt"))
    finally:
        algo.stop()
    trained = evaluation.load(checkpoint)
    world = evaluation.make_world(trained)
    agents = evaluation.GreedyAgents.of(trained, world)
    obs, infos = world.reset(seed=0)
    first, again = agents.act(obs, infos), agents.act(obs, infos)
    for aid, a in first.items():
        space = world.action_spaces[aid]
        assert space.contains(a) and np.array_equal(a, again[aid])  # in the env's units, deterministic
    assert cli.main(["evaluate", checkpoint, "--episodes", "2", "--json", str(tmp_path / "eval.json")]) == 0
    assert np.isfinite(json.loads((tmp_path / "eval.json").read_text())["team_return"]["mean"])
    assert cli.main(["evaluate", checkpoint, "--episodes", "1", "--action-delay", "3"]) == 0
    out = tmp_path / "robustness"
    assert cli.main(["robustness", checkpoint, "--action-delay", "0,2", "--episodes", "1", "--out", str(out)]) == 0
    assert len((out / "robustness.csv").read_text().splitlines()) == 1 + 2  # a header, a row per test delay
    capsys.readouterr()


@pytest.mark.ray
def test_damarl_train_runs_the_tuned_example(ray_session, tmp_path):
    """`damarl train dama_ppo_navigation`, one variant of its grid, one small iteration, evaluated."""
    from rllib_damarl import cli

    small = {
        "centralized_critic": "true",
        "aware": "true",
        "num_envs_per_env_runner": "2",
        "rollout_fragment_length": "50",
        "train_batch_size_per_learner": "100",
        "minibatch_size": "50",
        "num_epochs": "1",
        "evaluation_interval": "1",
        "evaluation_duration": "2",
    }
    sets = [arg for key, value in small.items() for arg in ("--set", f"{key}={value}")]
    args = ["train", "dama_ppo_navigation", "--storage", str(tmp_path), "--verbose", "0"]
    assert cli.main([*args, "--stop", "training_iteration=1", *sets]) == 0
    (trial,) = tmp_path.glob("navigation-dama-ppo/*/")
    assert list(trial.glob("checkpoint_*"))
    result = json.loads((trial / "result.json").read_text().splitlines()[-1])
    assert result["training_iteration"] == 1 and "evaluation" in result
    params = json.loads((trial / "params.json").read_text())
    assert params["centralized_critic"] is True and params["env_config"]["aware"] is True
