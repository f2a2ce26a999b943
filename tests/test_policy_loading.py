"""Frozen policies (``policies_to_train``) and policies started from a checkpoint (``load_policies``),
from the Python API and from a tuned-example YAML."""

from __future__ import annotations

import pytest
import torch

from rllib_damarl import DAMADDPGConfig, with_delays
from rllib_damarl.algorithms.dama_ddpg.dama_ddpg import NUM_JOINT_UPDATES_LIFETIME
from rllib_damarl.integration.policy_loading import LoadPolicies, module_dir
from rllib_damarl.tune import experiment_file as ef

AGENTS = ["agent_0", "agent_1"]


def tiny(seed: int = 0, **training):
    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": 2, "max_cycles": 10})
        .multi_agent(policies=AGENTS, policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=2)
        .training(
            num_steps_sampled_before_learning_starts=100,
            train_batch_size_per_learner=32,
            env_steps_per_update=20,
            **training,
        )
        .reporting(min_sample_timesteps_per_iteration=200)
        .debugging(seed=seed)
    )
    return with_delays(config, action_delay=1)


def learner_state(algo, pid) -> dict:
    module = algo.learner_group._learner.module[pid].unwrapped()
    return {k: v.clone() for k, v in module.state_dict().items()}


def runner_actor(algo, pid) -> dict:
    module = algo.env_runner.module[pid]
    return {k: v.clone() for k, v in module.actor.state_dict().items()}


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_policies_not_trained_stay_bit_identical(ray_session):
    algo = tiny().multi_agent(policies_to_train=["agent_0"]).build_algo()
    try:
        before = {pid: learner_state(algo, pid) for pid in AGENTS}
        assert any("target" in k for k in before["agent_1"])  # target nets are part of what must not move
        for _ in range(3):
            result = algo.train()
        assert result[NUM_JOINT_UPDATES_LIFETIME] > 0
        after = {pid: learner_state(algo, pid) for pid in AGENTS}
        assert same(before["agent_1"], after["agent_1"])
        assert not same(before["agent_0"], after["agent_0"])
    finally:
        algo.stop()


def test_load_policies_starts_a_policy_from_another_runs_checkpoint(ray_session, tmp_path):
    source = tiny(seed=1).build_algo()
    try:
        source.train()
        source.train()
        checkpoint = source.save_to_path(str(tmp_path / "source"))
        trained = learner_state(source, "agent_1")
    finally:
        source.stop()
    algo = (
        tiny(seed=2)
        .multi_agent(policies_to_train=["agent_0"])
        .callbacks(on_algorithm_init=LoadPolicies({"agent_1": checkpoint}))
        .build_algo()
    )
    try:
        assert same(learner_state(algo, "agent_1"), trained)
        assert not same(learner_state(algo, "agent_0"), learner_state(algo, "agent_1"))
        runner = runner_actor(algo, "agent_1")  # the env runner acts with the loaded actor
        assert same(runner, {k[len("actor.") :]: v for k, v in trained.items() if k.startswith("actor.")})
        algo.train()
        algo.train()
        assert same(learner_state(algo, "agent_1"), trained)  # and it stays frozen
    finally:
        algo.stop()
    # A saved module directory works as well as the algorithm checkpoint.
    assert module_dir(module_dir(checkpoint, "agent_1"), "agent_1") == module_dir(checkpoint, "agent_1")


def test_load_policies_errors(tmp_path, ray_session):
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        LoadPolicies({"prey": tmp_path / "nope"})
    with pytest.raises(ValueError, match="must map policy ids"):
        LoadPolicies({})
    source = tiny().build_algo()
    try:
        checkpoint = source.save_to_path(str(tmp_path / "ckpt"))
    finally:
        source.stop()
    with pytest.raises(ValueError, match=r"has no policy 'prey'; it has \['agent_0', 'agent_1'\]"):
        LoadPolicies({"prey": checkpoint})


YAML_EXP = {
    "env": "damarl/mpe_spread",
    "run": "DAMADDPG",
    "stop": {"training_iteration": 1},
    "config": {"env_config": {"N": 2}, "action_delay": 1},
}


def test_yaml_keys(tmp_path):
    exp = {**YAML_EXP, "config": {**YAML_EXP["config"], "policies_to_train": ["agent_0"]}}
    assert list(ef.build_config("x", exp).policies_to_train) == ["agent_0"]
    for key, value, message in (
        ("policies_to_train", ["agent_9"], r"policies_to_train name unknown policies \['agent_9'\]"),
        ("policies_to_train", "agent_0", "policies_to_train must be a list or mapping"),
        ("load_policies", {"agent_9": "x"}, r"load_policies name unknown policies \['agent_9'\]"),
        ("load_policies", {"agent_0": str(tmp_path / "none")}, "no such checkpoint"),
    ):
        bad = {**YAML_EXP, "config": {**YAML_EXP["config"], key: value}}
        with pytest.raises(ef.ExperimentFileError, match=message):
            ef.build_config("x", bad)


def test_yaml_configs_build_after_ray_shutdown_emptied_the_registry():
    from ray.tune.registry import ENV_CREATOR, TRAINABLE_CLASS, _global_registry

    from rllib_damarl.integration.env_factory import env_names

    for name in env_names():  # what ray.shutdown() does to Tune's registry
        _global_registry.unregister(ENV_CREATOR, name)
    _global_registry.unregister(TRAINABLE_CLASS, "DAMADDPG")
    assert ef.build_config("x", YAML_EXP).policies
