"""A checkpoint restores the whole learning state: weights, optimizers, target nets, counters, the
joint buffer with its sampling generator, and the exploration and learner noise generators. So on
an env whose episodes restart identically, with iterations that end at episode boundaries, N
iterations + save + restore in a new process + M iterations equal N + M iterations bit for bit."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns

from rllib_damarl import with_delays
from rllib_damarl.algorithms.dama_ddpg import (
    COMPONENT_ENV_RUNNER_ENVS,
    COMPONENT_EVAL_ENV_RUNNER_ENVS,
    COMPONENT_JOINT_REPLAY_BUFFER,
    DAMADDPG,
    DAMADDPGConfig,
)
from tests.probe_env import ProbeEnv

pytestmark = pytest.mark.ray

ROOT = Path(__file__).resolve().parents[1]
KINDS = {"a": ("box", 2), "b": ("discrete", 3)}  # a Box and a Discrete agent (Gaussian and Gumbel noise)


def game(store_buffer: bool = True, twin_q: bool = True) -> DAMADDPGConfig:
    """ProbeEnv (identical resets), 7-step episodes, one env: every iteration is two whole episodes."""
    config = (
        DAMADDPGConfig()
        .environment(ProbeEnv, env_config={"kinds": KINDS, "horizon": 7})
        .multi_agent(policies={"pa", "pb"}, policy_mapping_fn=lambda aid, *a, **k: "p" + aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1, rollout_fragment_length=7)
        .training(
            train_batch_size_per_learner=16,
            num_steps_sampled_before_learning_starts=14,
            env_steps_per_update=7,
            replay_buffer_capacity=500,
            twin_q=twin_q,
            store_buffer_in_checkpoints=store_buffer,
            exploration_initial_scale=0.5,
            exploration_anneal_timesteps=200,
            critic_lr=[[0, 0.01], [70, 0.001]],
        )
        .reporting(min_sample_timesteps_per_iteration=14)
        .debugging(seed=5)
    )
    if twin_q:  # TD3's target policy smoothing on the Box policy: the learner's noise stream too
        config = config.rl_module(
            algorithm_config_overrides_per_module={"pa": DAMADDPGConfig.overrides(target_action_noise=0.2)}
        )
    return with_delays(config, action_delay={"pa": 2, "pb": 1})


def fingerprint(algo) -> dict:
    """What a run has learned and where it stands: every learner weight and optimizer moment, every
    env runner's exploration streams, the buffer, the counters."""
    learner = algo.learner_group._learner
    pids = sorted(learner.module.keys())
    weights = {
        f"{pid}/{k}": v.detach().numpy().copy() for pid in pids for k, v in learner.module[pid].state_dict().items()
    }
    moments = {}
    for name, opt in learner._named_optimizers.items():
        for i, s in enumerate(opt.state.values()):
            for k, v in s.items():
                moments[f"{name}/{i}/{k}"] = np.asarray(v).copy()
    streams = algo.env_runner_group.foreach_env_runner(
        lambda r: {f"{r.worker_index}/{pid}": r.module[pid].noise_rng.get_state().numpy().copy() for pid in pids}
    )
    return {
        "weights": weights,
        "moments": moments,
        "noise": {k: v for runner in streams for k, v in runner.items()},  # every env runner's
        "buffer": (len(algo.replay_buffer), algo.replay_buffer.pos),
        "sampled": algo.metrics.peek(("env_runners", "num_env_steps_sampled_lifetime")),
        "updates": algo.metrics.peek("num_joint_updates_lifetime"),
    }


def assert_same(a: dict, b: dict) -> None:
    assert a["buffer"] == b["buffer"] and a["sampled"] == b["sampled"] and a["updates"] == b["updates"]
    for part in ("weights", "moments", "noise"):
        assert a[part].keys() == b[part].keys(), part
        for key in a[part]:
            np.testing.assert_array_equal(a[part][key], b[part][key], err_msg=f"{part} {key}")


def returns_of(algo, iterations: int) -> list[float]:
    return [algo.train()["env_runners"]["episode_return_mean"] for _ in range(iterations)]


def test_the_exploration_streams_travel_with_checkpoints_not_with_weight_syncs(ray_session, tmp_path):
    algo = game().build_algo()
    try:
        returns_of(algo, 3)
        runner, learner = algo.env_runner.module["pa"], algo.learner_group._learner.module["pa"]
        # The env runner drew noise; the weight syncs from the learner did not reset its stream.
        assert not torch.equal(runner.noise_rng.get_state(), learner.noise_rng.get_state())
        saved = fingerprint(algo)
        algo.save_to_path(str(tmp_path / "ckpt"))
        obs = {
            Columns.OBS: torch.as_tensor(
                np.random.default_rng(0).normal(size=(5, runner.observation_space.shape[0])), dtype=torch.float32
            )
        }
        before = runner.forward_exploration(obs, t=50)[Columns.ACTIONS]
    finally:
        algo.stop()
    restored = DAMADDPG.from_checkpoint(str(tmp_path / "ckpt"))
    try:
        assert_same(fingerprint(restored), saved)  # the state after restore is the saved one
        after = restored.env_runner.module["pa"].forward_exploration(obs, t=50)[Columns.ACTIONS]
        torch.testing.assert_close(after, before, rtol=0, atol=0)  # the same next exploratory actions
    finally:
        restored.stop()


CONTINUE = """
import json, sys, torch
torch.set_num_threads(1)
import ray
from rllib_damarl.integration.local_ray import start_local_ray
start_local_ray(1, log_to_driver=False)
from rllib_damarl.algorithms.dama_ddpg import DAMADDPG
from tests.test_checkpoint_state import fingerprint, returns_of
algo = DAMADDPG.from_checkpoint(sys.argv[1])
if len(sys.argv) > 4:  # the run of test_mid_episode_...: its curve and buffer rows too
    from tests.test_checkpoint_state import curve_of as returns_of
returns = returns_of(algo, int(sys.argv[2]))
import pickle
pickle.dump({"returns": returns, "fingerprint": fingerprint(algo)}, open(sys.argv[3], "wb"))
algo.stop()
ray.shutdown()
"""


def test_n_iterations_save_restore_in_a_new_process_m_iterations_is_n_plus_m_bit_for_bit(ray_session, tmp_path):
    import pickle

    algo = game().build_algo()
    try:
        first = returns_of(algo, 3)
        algo.save_to_path(str(tmp_path / "ckpt"))
        uninterrupted = returns_of(algo, 3)
        expected = fingerprint(algo)
    finally:
        algo.stop()
    proc = subprocess.run(
        [sys.executable, "-c", CONTINUE, str(tmp_path / "ckpt"), "3", str(tmp_path / "out.pkl")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    resumed = pickle.loads((tmp_path / "out.pkl").read_bytes())
    assert len(first) == 3 and resumed["returns"] == uninterrupted
    assert_same(resumed["fingerprint"], expected)


def mid_episode_game(remote_runners: int = 0, sample_during_update: bool = False) -> DAMADDPGConfig:
    """Navigation with random delays (per step for agent_0, per episode for agent_1): random resets,
    random delays and, with 10-step episodes and 7-step fragments on 2 envs, iterations that end in
    the middle of episodes; exploring evaluations (RLlib's default) by timesteps every other iteration,
    whose envs go on from one evaluation to the next (RLlib reseeds them only by episodes)."""
    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": 2, "max_cycles": 10})
        .multi_agent(policies={"agent_0", "agent_1"}, policy_mapping_fn=lambda aid, *a, **k: aid)
        .env_runners(num_env_runners=remote_runners, num_envs_per_env_runner=2, rollout_fragment_length=7)
        .training(
            train_batch_size_per_learner=16,
            num_steps_sampled_before_learning_starts=20,
            env_steps_per_update=5,
            replay_buffer_capacity=500,
            store_buffer_in_checkpoints=True,
            store_envs_in_checkpoints=True,
            exploration_anneal_timesteps=300,
            sample_during_update=sample_during_update,
        )
        .reporting(min_sample_timesteps_per_iteration=14)
        .evaluation(evaluation_interval=2, evaluation_duration=24, evaluation_duration_unit="timesteps")
        .debugging(seed=11)
    )
    return with_delays(
        config, action_delay={"agent_0": {"uniform": [0, 3], "per": "step"}, "agent_1": {"uniform": [1, 2]}}
    )


def curve_of(algo, iterations: int) -> list:
    """Per iteration: the training return, the evaluation's (None without one) and the rows the
    buffer got (every value of every column)."""

    def finite(ret):  # NaN: no episode ended in the iteration
        return None if ret is None or np.isnan(ret) else ret

    out = []
    for _ in range(iterations):
        before = algo.replay_buffer.pos
        result = algo.train()
        rows = {
            pid: {col: arr[before : algo.replay_buffer.pos].tolist() for col, arr in cols.items()}
            for pid, cols in algo.replay_buffer.data.items()
        }
        evaluation = result.get("evaluation", {}).get("env_runners", {}).get("episode_return_mean")
        interval = algo.config.evaluation_interval
        if not interval or algo.iteration % interval:  # none ran: RLlib repeats the last one's results
            evaluation = None
        out.append((finite(result["env_runners"].get("episode_return_mean")), finite(evaluation), rows))
    return out


# Local and serial (the campaign presets), remote and sampling during updates (the default).
@pytest.mark.parametrize("remote_runners, sample_during_update", [(0, False), (1, True)])
def test_mid_episode_save_restore_in_a_new_process_continues_bit_for_bit(
    ray_session, tmp_path, remote_runners, sample_during_update
):
    """store_envs_in_checkpoints: saved in the middle of episodes (random resets and delays), a
    restored run in a new process samples the same rows, trains the same weights and reports the
    same returns as the run that went on; with the local runner sampling, and with a remote one
    sampling during updates (the checkpoint holds the fragment that was in flight)."""
    import pickle

    algo = mid_episode_game(remote_runners, sample_during_update).build_algo()
    try:
        curve_of(algo, 3)
        lengths = algo.env_runner_group.foreach_env_runner(
            lambda r: [s.length for s in r._summaries] if r.env is not None else [], local_env_runner=not remote_runners
        )
        assert any(0 < n < 10 for ns in lengths for n in ns), f"not mid-episode: {lengths}"
        algo.save_to_path(str(tmp_path / "ckpt"))
        uninterrupted = curve_of(algo, 4)
        expected = fingerprint(algo)
    finally:
        algo.stop()
    proc = subprocess.run(
        [sys.executable, "-c", CONTINUE, str(tmp_path / "ckpt"), "4", str(tmp_path / "out.pkl"), "curve"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    resumed = pickle.loads((tmp_path / "out.pkl").read_bytes())
    assert sum(ev is not None for _, ev, _ in uninterrupted) == 2, "an evaluation at iterations 4 and 6"
    assert resumed["returns"] == uninterrupted
    assert_same(resumed["fingerprint"], expected)


def test_without_the_envs_a_restored_run_starts_new_episodes_and_not_components_leaves_parts_out(ray_session, tmp_path):
    left_out = [COMPONENT_JOINT_REPLAY_BUFFER, COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS]
    algo = mid_episode_game().build_algo()
    try:
        curve_of(algo, 2)
        assert set(left_out) <= set(algo.get_state(not_components=["learner_group"]))
        lean = algo.get_state(not_components=left_out)
        assert not set(left_out) & set(lean)
        algo.save_to_path(str(tmp_path / "ckpt"), state=lean)
        sampled = algo.metrics.peek(("env_runners", "num_env_steps_sampled_lifetime"))
    finally:
        algo.stop()
    restored = DAMADDPG.from_checkpoint(str(tmp_path / "ckpt"))
    try:
        assert restored._refilling and len(restored.replay_buffer) == 0
        assert restored.env_runner._needs_initial_reset  # its envs are new: the next sample resets them
        assert restored.eval_env_runner._needs_initial_reset
        assert restored.metrics.peek(("env_runners", "num_env_steps_sampled_lifetime")) == sampled
    finally:
        restored.stop()


def test_restoring_without_the_buffer_warns_and_warms_up_again(ray_session, tmp_path, caplog):
    algo = game(store_buffer=False, twin_q=False).build_algo()
    try:
        returns_of(algo, 2)
        algo.save_to_path(str(tmp_path / "ckpt"))
    finally:
        algo.stop()
    with caplog.at_level(logging.WARNING, logger="rllib_damarl.algorithms.dama_ddpg.dama_ddpg"):
        restored = DAMADDPG.from_checkpoint(str(tmp_path / "ckpt"))
    try:
        assert "restored without its replay buffer" in caplog.text and restored._refilling
        updates = restored.metrics.peek("num_joint_updates_lifetime")
        restored.train()  # 14 env steps of random actions refill the buffer: no update yet
        assert len(restored.replay_buffer) == 14 and restored.metrics.peek("num_joint_updates_lifetime") == updates
        restored.train()
        assert not restored._refilling and restored.metrics.peek("num_joint_updates_lifetime") > updates
    finally:
        restored.stop()
