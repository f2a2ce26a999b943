"""``sample_during_update``: the next fragments are sampled while the learner updates. A fragment is
sampled with the weights of exactly one update round before the learner's when it reaches the
buffer (the serial loop's: the learner's own), the update ratio is counted as in the serial loop,
and the serial loop is what it was."""

from __future__ import annotations

import copy

import pytest
import torch
from ray.rllib.core.columns import Columns

from rllib_damarl import with_delays
from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig
from tests.probe_env import ProbeEnv

pytestmark = pytest.mark.ray

BOX_KINDS = {"a": ("box", 2), "c": ("box", 1)}  # Box actions only: a greedy action is the actor's output


def greedy_game(sample_during_update: bool | None) -> DAMADDPGConfig:
    """One remote runner, 2 envs x 10 steps = one 20-step fragment per iteration, one update per 10
    env steps (2 per round) after 40 warm-up steps, no exploration noise (the actions are the actor's)."""
    config = (
        DAMADDPGConfig()
        .environment(ProbeEnv, env_config={"kinds": BOX_KINDS, "horizon": 7})
        .multi_agent(policies={"pa", "pc"}, policy_mapping_fn=lambda aid, *a, **k: "p" + aid)
        .env_runners(num_env_runners=1, num_envs_per_env_runner=2, rollout_fragment_length=10)
        .training(
            train_batch_size_per_learner=16,
            num_steps_sampled_before_learning_starts=40,
            env_steps_per_update=10,
            replay_buffer_capacity=2000,
            exploration_initial_scale=0.0,
            sample_during_update=sample_during_update,
        )
        .reporting(min_sample_timesteps_per_iteration=20)
        .debugging(seed=3)
    )
    return with_delays(config, action_delay=1)


@pytest.mark.parametrize("sample_during_update, lag", [(False, 0), (None, 1)])  # None: the default
def test_a_fragment_is_sampled_with_the_weights_of_exactly_one_round_before(ray_session, sample_during_update, lag):
    """Iteration i adds the rows of one fragment. Serial: sampled with the weights at the end of
    iteration i - 1. sample_during_update: with those at the end of iteration i - 2 (requested
    before iteration i - 1's update, sampled beside it). Checked row by row: every stored action is
    the actor of those weights applied to the stored observation, and not the other one's."""
    algo = greedy_game(sample_during_update).build_algo()
    try:
        learner = algo.learner_group._learner
        actors = [{pid: copy.deepcopy(learner.module[pid].unwrapped()) for pid in ("pa", "pc")}]  # after iteration 0
        updates = []
        for i in range(1, 7):
            before = algo.replay_buffer.pos
            result = algo.train()
            actors.append({pid: copy.deepcopy(learner.module[pid].unwrapped()) for pid in ("pa", "pc")})
            updates.append(result["num_joint_updates_lifetime"] if "num_joint_updates_lifetime" in result else 0)
            assert algo.replay_buffer.pos - before == 20
            if i <= 2:  # warm-up: uniform random actions
                continue
            assert result["weights_lag"] == lag
            for pid in ("pa", "pc"):
                obs = torch.from_numpy(algo.replay_buffer.data[pid][Columns.OBS][before : before + 20])
                stored = torch.from_numpy(algo.replay_buffer.data[pid][Columns.ACTIONS][before : before + 20])

                def greedy(module, obs=obs, shape=stored.shape):
                    with torch.no_grad():
                        out = module._forward_inference({Columns.OBS: obs.reshape(-1, obs.shape[-1])})
                    return out[Columns.ACTIONS].reshape(shape)

                torch.testing.assert_close(stored, greedy(actors[i - 1 - lag][pid]), rtol=0, atol=1e-6)
                assert not torch.allclose(stored, greedy(actors[i - lag][pid]), atol=1e-4)  # not the other weights
        # the ratio, counted alike in both loops: 2 updates per 20-step fragment from iteration 2 on
        assert updates == [0, 2, 4, 6, 8, 10]
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] == 120
        for pid in ("pa", "pc"):  # algo.get_module (the local env runner's) holds the learner's weights
            local, trained = algo.get_module(pid).state_dict(), actors[-1][pid].state_dict()
            for name, tensor in local.items():
                torch.testing.assert_close(tensor, trained[name], rtol=0, atol=0)
    finally:
        algo.stop()


def test_sample_during_update_needs_a_remote_env_runner_and_a_bool_or_none():
    config = greedy_game(True).env_runners(num_env_runners=0)
    with pytest.raises(ValueError, match=r"sample_during_update needs at least one remote env runner"):
        config.validate()
    with pytest.raises(ValueError, match=r"sample_during_update must be True, False or None, got 'yes'"):
        greedy_game(True).training(sample_during_update="yes").validate()


def test_by_default_new_configs_sample_during_updates_with_one_remote_env_runner():
    """The default (None) samples during updates whenever there is a remote env runner (one by
    default) and is the serial loop without; False is always the serial loop."""
    default = DAMADDPGConfig()
    assert default.sample_during_update is None and default.num_env_runners == 1
    assert default.samples_during_update
    assert not DAMADDPGConfig().env_runners(num_env_runners=0).samples_during_update
    assert not DAMADDPGConfig().training(sample_during_update=False).samples_during_update
    assert DAMADDPGConfig().env_runners(num_env_runners=2).samples_during_update
    greedy_game(None).env_runners(num_env_runners=0).validate()  # no error: the serial loop
