"""The catalogue of bad inputs and their one-line errors: ``DAMADDPGConfig.validate()`` rejects what
cannot be right, and every user error of the ``damarl`` command prints one line and exits 2 before
any Tune run starts or any results directory is created. (Delay keywords: ``test_errors.py``.)"""

from __future__ import annotations

import errno
import json
import os
import pickle
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from rllib_damarl import DAMADDPGConfig, cli, with_delays
from tests.probe_env import ProbeEnv


# -- validate() -------------------------------------------------------------------------------------
def game() -> DAMADDPGConfig:
    return (
        DAMADDPGConfig()
        .environment("damarl/stop_on_target", env_config={"num_agents": 2})
        .multi_agent(policies={"agent_0", "agent_1"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )


OVERRIDE = DAMADDPGConfig.overrides

CONFIG_CASES = [
    ({"gamma": 7}, r"gamma must be a number >= 0 and <= 1, got 7"),
    ({"gamma": -1}, r"gamma must be a number >= 0 and <= 1, got -1"),
    ({"gamma": "0.9"}, r"gamma must be a number >= 0 and <= 1, got '0.9'"),
    ({"gamma": {"x": 1}}, r"gamma must be a number >= 0 and <= 1, got \{'x': 1\}"),
    ({"tau": 0}, r"tau must be a number > 0 and <= 1, got 0"),
    ({"train_batch_size_per_learner": 0}, r"train_batch_size_per_learner must be a whole number >= 1, got 0"),
    ({"actor_lr": 0}, r"actor_lr must be a positive number or a schedule, got 0"),
    ({"critic_lr": [[0, 0.01], [1000, -0.001]]}, r"critic_lr schedule must be .* every lr > 0"),
    ({"actor_lr": [[100, 0.01]]}, r"actor_lr schedule must be \[\[timestep, lr\], \.\.\.\] starting at timestep 0"),
    ({"centralized_critic": 1}, r"centralized_critic must be True or False, got 1"),
    ({"twin_q": "yes"}, r"twin_q must be True or False, got 'yes'"),
    ({"exploration_anneal_timesteps": -1}, r"exploration_anneal_timesteps must be a whole number >= 0"),
    ({"grad_clip": -1.0}, r"grad_clip must be a number > 0, got -1.0"),
    ({"actor_regularization": -0.1}, r"actor_regularization must be a number >= 0"),
    ({"num_steps_sampled_before_learning_starts": -5}, r"num_steps_sampled_before_learning_starts must be a whole"),
    ({"gumbel_tau": 0}, r"gumbel_tau must be a number > 0, got 0"),
    ({"gumbel_tau": -1}, r"gumbel_tau must be a number > 0, got -1"),
    ({"exploration_initial_scale": -0.1}, r"exploration_initial_scale must be a number >= 0"),
    ({"actor_hiddens": [64, 0]}, r"actor_hiddens must be a list of positive layer sizes"),
    ({"target_action_noise": -0.1}, r"target_action_noise must be a number >= 0"),
    ({"store_envs_in_checkpoints": "yes"}, r"store_envs_in_checkpoints must be True or False, got 'yes'"),
    ({"critic_policies": "agent_0"}, r"critic_policies must be a non-empty list of policy ids or None, got 'agent_0'"),
    ({"actor_loss_others": "current"}, r"actor_loss_others must be 'replay' or 'policy', got 'current'"),
    ({"critic_policies": []}, r"critic_policies must be a non-empty list of policy ids or None, got \[\]"),
    (
        {"critic_policies": ["agent_0", "prey"]},
        r"critic_policies names unknown policies \['prey'\]; policies: "
        r"\['agent_0', 'agent_1'\]",
    ),
]


@pytest.mark.parametrize("settings, message", CONFIG_CASES, ids=[str(c[0]) for c in CONFIG_CASES])
def test_validate_rejects_settings_that_cannot_be_right(settings, message):
    with pytest.raises(ValueError, match=message):
        game().training(**settings).validate()


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"num_env_runners": -1}, r"num_env_runners must be a whole number >= 0, got -1"),
        ({"num_env_runners": 1.5}, r"num_env_runners must be a whole number >= 0, got 1.5"),
    ],
)
def test_validate_rejects_env_runner_counts_that_would_fail_in_an_actor(settings, message):
    with pytest.raises(ValueError, match=message):
        game().env_runners(**settings).validate()
    with pytest.raises(ValueError, match=r"evaluation_num_env_runners must be a whole number >= 0, got -2"):
        game().evaluation(evaluation_num_env_runners=-2).validate()


def test_validate_rejects_a_bad_seed_and_bad_per_policy_overrides():
    with pytest.raises(ValueError, match=r"seed must be a whole number or None, got 'notanint'"):
        game().debugging(seed="notanint").validate()
    with pytest.raises(ValueError, match=r"overrides_per_module names unknown policies \['nobody'\]"):
        game().rl_module(algorithm_config_overrides_per_module={"nobody": OVERRIDE(gamma=0.9)}).validate()
    with pytest.raises(ValueError, match=r"policy 'agent_0': tau must be a number > 0 and <= 1, got 0"):
        game().rl_module(algorithm_config_overrides_per_module={"agent_0": OVERRIDE(tau=0)}).validate()
    game().rl_module(algorithm_config_overrides_per_module={"agent_0": OVERRIDE(tau=0.5)}).validate()  # fine


class LockedEnv(ProbeEnv):
    """Holds what no pickle can hold."""

    def __init__(self, config=None):
        super().__init__(config)
        import threading

        self.lock = threading.Lock()


def test_envs_in_checkpoints_need_the_lean_path_and_envs_that_pickle():
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    with pytest.raises(
        ValueError,
        match=r"store_envs_in_checkpoints needs the lean sampling path \(env_runner_cls "
        r"JointEnvRunner, the default\), got env_runner_cls=.*MultiAgentEnvRunner",
    ):
        game().training(store_envs_in_checkpoints=True).env_runners(env_runner_cls=MultiAgentEnvRunner).validate()
    with pytest.raises(ValueError, match=r"store_envs_in_checkpoints needs the lean sampling path"):  # NumPy's True
        game().training(store_envs_in_checkpoints=np.True_).env_runners(env_runner_cls=MultiAgentEnvRunner).validate()

    from rllib_damarl import DAMAPPOConfig

    for algo_config in (DAMADDPGConfig, DAMAPPOConfig):  # both algorithms' env runners
        config = with_delays(
            algo_config()
            .environment(LockedEnv)
            .training(store_envs_in_checkpoints=True)
            .multi_agent(policies={"a", "b"}, policy_mapping_fn=lambda aid, *a, **k: aid),
            action_delay=1,
        )
        config.validate()  # (DAMA-PPO's validate() chooses its env runner)
        runner = config.env_runner_cls(config=config)
        try:
            with pytest.raises(
                ValueError,
                match=r"store_envs_in_checkpoints: the sub-env \(.*DelayedMultiAgentEnv > "
                r"LockedEnv\) cannot be pickled \(TypeError: "
                r"cannot pickle '_thread.lock' object\); turn training\(store_envs_in_"
                r"checkpoints=False\) for this env",
            ):
                runner.get_sampling_state()
        finally:
            runner.stop()


def test_validate_rejects_action_spaces_the_actors_cannot_emit():
    class MultiDiscreteEnv(ProbeEnv):
        def __init__(self, config=None):
            super().__init__(config)
            self.action_spaces["a"] = gym.spaces.MultiDiscrete([2, 3])

    config = (
        DAMADDPGConfig()
        .environment(MultiDiscreteEnv, env_config={"kinds": {"a": ("box", 2), "b": ("box", 1)}})
        .multi_agent(policies={"a", "b"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )
    with pytest.raises(ValueError, match=r"agent 'a' has action space MultiDiscrete\(\[2 3\]\); DAMA-DDPG's actors"):
        config.validate()


def test_delays_no_shorter_than_the_episode():
    with pytest.raises(
        ValueError,
        match=r"agent 'agent_0': an action delay of 8 steps is not shorter than the "
        r"episode \(8 steps\): none of its chosen actions would ever execute",
    ):
        with_delays(
            game().environment("damarl/stop_on_target", env_config={"num_agents": 2, "max_steps": 8}), action_delay=8
        )
    with pytest.raises(ValueError, match=r"an observation delay of 30 steps is not shorter than the episode \(25"):
        with_delays(DAMADDPGConfig().environment("damarl/mpe_spread", env_config={"N": 2}), observation_delay=30)


# -- the command line: train --------------------------------------------------------------------------
BASE = """\
tiny:
  env: damarl/stop_on_target
  run: DAMADDPG
  stop: {training_iteration: 1}
  config:
    env_config: {num_agents: 2, max_steps: 8}
    action_delay: 1
    num_env_runners: 0
    num_envs_per_env_runner: 1
    rollout_fragment_length: 8
    min_sample_timesteps_per_iteration: 16
    num_steps_sampled_before_learning_starts: 8
    train_batch_size_per_learner: 8
    env_steps_per_update: 8
"""

TRAIN_CASES = [
    (["--set", "num_env_runners=3"], "a trial needs 4 CPUs (the learner's and its env runners')"),
    (["--num-cpus", "0"], "--num-cpus must be >= 1, got 0"),
    (["--set", "env_config.bogus=3"], "unknown env_config keys ['bogus'] for damarl/stop_on_target"),
    (["--set", "gamma=7"], "gamma must be a number >= 0 and <= 1, got 7"),
    (["--set", "gamma=-1"], "gamma must be a number >= 0 and <= 1, got -1"),
    (["--set", "seed=notanint"], "seed must be a whole number or None, got 'notanint'"),
    (["--set", "gamma.x=1"], "gamma must be a number >= 0 and <= 1, got {'x': 1}"),
    (["--set", "gumbel_tau=0"], "gumbel_tau must be a number > 0, got 0"),
    (["--stop", "training_iteration=abc"], "stop condition training_iteration='abc': the bound must be a number"),
    (["--stop", "training_iteration=-1"], "stop condition training_iteration=-1: the bound must be > 0"),
    (["--stop", "env_runners//episode_return_mean=1"], "stop condition 'env_runners//episode_return_mean': an empty"),
    (["--stop", "/training_iteration=1"], "stop condition '/training_iteration': an empty part between slashes"),
    (["--num-samples", "0"], "--num-samples must be >= 1, got 0"),
    (["--set", "action_delay=100"], "an action delay of 100 steps is not shorter than the episode (8 steps)"),
    (  # a bad later value of a grid search, found before Tune starts (not only the first value)
        ["--set", "action_delay={grid_search: [1, 100]}"],
        "experiment 'tiny' (config.action_delay = 100 of its grid_search): ",
    ),
    (
        ["--set", "gamma={grid_search: [0.9, 0.95, 7]}"],
        "(config.gamma = 7 of its grid_search): DAMADDPGConfig: gamma must be a number",
    ),
    (["--address", "127.0.0.1:1"], "--address 127.0.0.1:1: no Ray cluster there"),
    (["--storage", "{tmp}/a_file"], "a_file is a file, not a directory"),
    (["--storage", "{tmp}/a_file/results"], "a_file is a file, so"),
]


def one_line_error(capsys, argv: list[str], needle: str) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("extra, needle", TRAIN_CASES, ids=[" ".join(c[0]) for c in TRAIN_CASES])
def test_train_errors_come_before_any_run(tmp_path, capsys, extra, needle):
    (tmp_path / "tiny.yaml").write_text(BASE)
    (tmp_path / "a_file").write_text("not a directory")
    storage = tmp_path / "results"
    extra = [e.replace("{tmp}", str(tmp_path)) for e in extra]
    one_line_error(capsys, ["train", str(tmp_path / "tiny.yaml"), "--storage", str(storage), *extra], needle)
    assert not storage.exists()


ENV_CASES = [
    ("damarl/nope", "unknown env 'damarl/nope': give a registered env name (damarl/intersection, "),
    ("no_such_module:Env", "env 'no_such_module:Env': cannot import 'no_such_module'"),
    ("rllib_damarl.envs:NoSuchEnv", "env 'rllib_damarl.envs:NoSuchEnv': 'rllib_damarl.envs' has no 'NoSuchEnv'"),
    ("rllib_damarl.envs:MPE_ENVS", "env 'rllib_damarl.envs:MPE_ENVS' is not a class or env creator"),
]


@pytest.mark.parametrize("env, needle", ENV_CASES, ids=[c[0] for c in ENV_CASES])
def test_an_env_that_is_neither_registered_nor_importable(tmp_path, capsys, env, needle):
    (tmp_path / "tiny.yaml").write_text(BASE.replace("damarl/stop_on_target", env))
    one_line_error(capsys, ["train", str(tmp_path / "tiny.yaml"), "--storage", str(tmp_path / "r")], needle)
    assert not (tmp_path / "r").exists()


def test_train_names_the_tuned_examples_when_the_file_is_missing(tmp_path, capsys):
    from rllib_damarl.tune import tuned_examples

    one_line_error(
        capsys,
        ["train", "quickstrat"],
        f"no such file or tuned example: quickstrat; the tuned examples are {', '.join(tuned_examples.names())} ",
    )
    assert {"delay_models", "fig4_cooperative_tasks", "quickstart"} <= set(tuned_examples.names())


@pytest.mark.ray
def test_a_stop_condition_on_an_unknown_metric_stops_with_an_error(ray_session, tmp_path, capsys):
    (tmp_path / "tiny.yaml").write_text(BASE)
    one_line_error(
        capsys,
        [
            "train",
            str(tmp_path / "tiny.yaml"),
            "--storage",
            str(tmp_path / "r"),
            "--verbose",
            "0",
            "--stop",
            "bogus_metric=3",
        ],
        "stop condition 'bogus_metric' is not in the training results",
    )


# -- the command line: evaluate, crossplay, robustness -----------------------------------------------
@pytest.fixture(scope="module")
def checkpoints(ray_session, tmp_path_factory):
    """A stop_on_target run (Box actions, 8-step episodes) and a speaker-listener run (a Discrete
    speaker), one iteration each."""
    out = {}
    root = tmp_path_factory.mktemp("ckpts")
    settings = dict(train_batch_size_per_learner=8, num_steps_sampled_before_learning_starts=8, env_steps_per_update=8)
    games = {
        "target": (
            DAMADDPGConfig().environment("damarl/stop_on_target", env_config={"num_agents": 2, "max_steps": 8}),
            ["agent_0", "agent_1"],
        ),
        "speaker": (
            DAMADDPGConfig().environment(
                "damarl/mpe_speaker_listener",
                env_config={"max_cycles": 8, "continuous_actions": {"speaker_0": False, "listener_0": True}},
            ),
            ["listener_0", "speaker_0"],
        ),
    }
    for name, (config, agents) in games.items():
        config = config.multi_agent(policies=set(agents), policy_mapping_fn=lambda aid, *a, **k: aid)
        config = with_delays(
            config.training(**settings)
            .reporting(min_sample_timesteps_per_iteration=16)
            .env_runners(num_envs_per_env_runner=1, rollout_fragment_length=8),
            action_delay=1,
        )
        algo = config.build_algo()
        algo.train()
        out[name] = algo.save_to_path(str(root / name))
        algo.stop()
    return out


EVALUATE_CASES = [
    ("target", ["--episodes", "0"], "--episodes must be >= 1, got 0"),
    ("target", ["--episodes", "-5"], "--episodes must be >= 1, got -5"),
    ("target", ["--action-delay", "abc"], "action_delay must be a number or a mapping, got 'abc'"),
    ("target", ["--action-delay", "-1"], "agent 'agent_0': action_delay must be a finite number >= 0, got -1"),
    ("target", ["--action-delay", "nan"], "action_delay must be a number or a mapping, got 'nan'"),
    ("target", ["--action-delay", "nobody=2"], "action_delay names unknown agent or policy 'nobody'"),
    ("target", ["--action-delay", "agent_0=1,agent_0=3"], "bad delay 'agent_0=1,agent_0=3': 'agent_0' is given twice"),
    ("target", ["--action-delay", "0.4s"], "is in seconds but no dt (seconds per env step) was given"),
    ("target", ["--action-delay", "100"], "an action delay of 100 steps is not shorter than the episode"),
    ("target", ["--observation-delay", "abc"], "observation_delay must be a number or a mapping, got 'abc'"),
    ("speaker", ["--action-delay", "1.5"], "agent 'speaker_0': action delay of 1.5 steps is not a whole number"),
    ("target", ["--render", "x.gif"], "cannot render 'damarl/stop_on_target'"),
]


@pytest.mark.ray
@pytest.mark.parametrize("run, extra, needle", EVALUATE_CASES, ids=[" ".join(c[1]) for c in EVALUATE_CASES])
def test_evaluate_errors(checkpoints, capsys, tmp_path, monkeypatch, run, extra, needle):
    monkeypatch.chdir(tmp_path)
    one_line_error(capsys, ["evaluate", checkpoints[run], *extra], needle)


@pytest.mark.ray
def test_evaluate_json_into_a_new_directory_and_crossplay_errors(checkpoints, capsys, tmp_path):
    out = tmp_path / "new" / "dir" / "e.json"
    assert cli.main(["evaluate", checkpoints["target"], "--episodes", "1", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["episodes"] == 1
    one_line_error(
        capsys,
        ["crossplay", checkpoints["target"], checkpoints["speaker"]],
        "crossplay needs checkpoints of one task (same env and env_config)",
    )
    one_line_error(
        capsys,
        ["crossplay", checkpoints["target"], checkpoints["target"]],
        "crossplay needs a task with predators (agents named adversary*) and prey",
    )
    one_line_error(capsys, ["robustness", checkpoints["target"], "--action-delay", "abc"], "bad test delay 'abc'")


@pytest.mark.ray
def test_checkpoints_that_cannot_be_evaluated(ray_session, tmp_path, capsys, monkeypatch):
    from ray.rllib.algorithms.ppo import PPOConfig

    monkeypatch.setattr(sys, "path", list(sys.path))  # cli.main may add the current directory

    ppo_config = (
        PPOConfig()
        .environment("damarl/stop_on_target", env_config={"num_agents": 2})
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda aid, *a, **k: "shared")
    )
    algo = (
        with_delays(ppo_config, action_delay=1)
        .env_runners(num_env_runners=0)
        .training(train_batch_size_per_learner=32, minibatch_size=16, num_epochs=1)
        .build_algo()
    )
    ppo = algo.save_to_path(str(tmp_path / "ppo"))
    algo.stop()
    one_line_error(capsys, ["evaluate", ppo], "is a PPO checkpoint; greedy evaluation here plays DAMA-DDPG and")
    # A checkpoint whose config needs a module that is not importable (a user's env elsewhere).
    (tmp_path / "gone" / "learner_group" / "learner" / "rl_module").mkdir(parents=True)
    (tmp_path / "gone" / "rllib_checkpoint.json").write_text("{}")
    (tmp_path / "mod").mkdir()
    (tmp_path / "mod" / "user_env_mod.py").write_text("class UserEnv:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path / "mod"))
    import user_env_mod

    (tmp_path / "gone" / "class_and_ctor_args.pkl").write_bytes(pickle.dumps({"class": user_env_mod.UserEnv}))
    monkeypatch.delitem(sys.modules, "user_env_mod")
    sys.path.remove(str(tmp_path / "mod"))
    one_line_error(capsys, ["evaluate", str(tmp_path / "gone")], "needs the module 'user_env_mod'")
    # From the directory that holds it, it imports (as `python -m` would): the next error is the checkpoint's own.
    monkeypatch.chdir(tmp_path / "mod")
    assert cli.main(["evaluate", str(tmp_path / "gone")]) == 2
    assert "user_env_mod" not in capsys.readouterr().err
    monkeypatch.delitem(sys.modules, "user_env_mod", raising=False)


# -- no silent NaN ------------------------------------------------------------------------------------
def test_a_non_finite_transition_never_enters_the_joint_buffer():
    import numpy as np
    from ray.rllib.core.columns import Columns

    from rllib_damarl.algorithms.dama_ddpg import JointReplayBuffer
    from rllib_damarl.algorithms.dama_ddpg.joint_replay_buffer import JointSamples

    def samples(field=None, value=np.nan):
        cols = {
            Columns.OBS: np.zeros((3, 2, 4), np.float32),
            Columns.NEXT_OBS: np.zeros((3, 2, 4), np.float32),
            Columns.ACTIONS: np.zeros((3, 2, 1), np.float32),
            Columns.REWARDS: np.zeros((3, 2), np.float32),
            Columns.TERMINATEDS: np.zeros((3, 2), bool),
        }
        if field is not None:
            cols[field][1, 1] = value
        return JointSamples({"p": cols}, 3, 6)

    buffer = JointReplayBuffer(10, {"p": ["a", "b"]})
    assert buffer.add([samples()]) == 3
    with pytest.raises(ValueError, match=r"agent 'b' \(policy 'p'\): a non-finite rewards \(nan\) at env step 1"):
        buffer.add([samples(Columns.REWARDS)])
    with pytest.raises(ValueError, match=r"agent 'b' \(policy 'p'\): a non-finite new_obs .* at env step 1"):
        buffer.add([samples(Columns.NEXT_OBS, np.inf)])
    assert len(buffer) == 3  # nothing of the refused chunks was written


@pytest.mark.ray
def test_non_finite_gradients_stop_the_run(ray_session):
    import torch

    config = with_delays(
        game().environment("damarl/stop_on_target", env_config={"num_agents": 2, "max_steps": 8}), action_delay=1
    ).env_runners(num_envs_per_env_runner=1, rollout_fragment_length=8)
    algo = config.build_algo()
    try:
        learner = algo.learner_group._learner
        grads = {ref: torch.zeros_like(p) for ref, p in learner._params.items()}
        learner.apply_gradients(grads)  # finite: fine
        ref = next(
            iter(learner.filter_param_dict_for_optimizer(grads, learner.get_optimizers_for_module("agent_1")[0][1]))
        )
        grads[ref] = torch.full_like(grads[ref], float("nan"))
        with pytest.raises(FloatingPointError, match=r"non-finite gradients .* for agent_1 \((actor|critic)\)"):
            learner.apply_gradients(grads)
    finally:
        algo.stop()


def test_version_and_typing_marker(capsys):
    from rllib_damarl import __version__

    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.strip() == f"rllib-damarl {__version__}"
    import rllib_damarl

    assert (Path(rllib_damarl.__file__).parent / "py.typed").is_file()


def test_each_choice_gives_every_grid_value_once_without_the_product():
    from rllib_damarl.delays.config import each_choice

    exp = {"a": {"grid_search": [1, 2]}, "b": {"c": {"grid_search": ["x", "y"]}, "e": 3}, "d": 0}
    assert each_choice(exp) == [
        ("a = 1", {"a": 1, "b": {"c": "x", "e": 3}, "d": 0}),
        ("a = 2", {"a": 2, "b": {"c": "x", "e": 3}, "d": 0}),
        ("b.c = 'x'", {"a": 1, "b": {"c": "x", "e": 3}, "d": 0}),
        ("b.c = 'y'", {"a": 1, "b": {"c": "y", "e": 3}, "d": 0}),
    ]
    assert each_choice({"a": 1}) == [(None, {"a": 1})]


# -- malformed experiment files and overrides ---------------------------------------------------------
STRUCTURE_CASES = [
    (BASE.replace("stop: {training_iteration: 1}", "stop: [training_iteration, 1]"), "stop must be a mapping"),
    (BASE.replace("stop: {training_iteration: 1}", "stop: 1"), "'tiny': stop must be a mapping (KEY: VALUE lines)"),
    (BASE.split("  config:")[0] + "  config: [gamma, 0.9]\n", "'tiny': config must be a mapping"),
    (BASE.split("  config:")[0] + "  config: gamma=0.9\n", "config must be a mapping (KEY: VALUE lines), got 'gamma"),
    ("tiny: damarl/stop_on_target\n", "experiment 'tiny' must be a mapping with env, run, stop, config"),
    ("- tiny\n- other\n", "expected a mapping of experiment names to {env, run, stop, config}"),
    (BASE + "  num_samples: many\n", "'tiny': num_samples must be a whole number >= 1, got 'many'"),
    (BASE + "  num_samples: 0\n", "num_samples must be a whole number >= 1, got 0"),
    (BASE + "  checkpoint_freq: -1\n", "'tiny': checkpoint_freq must be a whole number >= 0, got -1"),
    (BASE + "  checkpoint_freq: 2.5\n", "checkpoint_freq must be a whole number >= 0, got 2.5"),
    (BASE + "  max_failures: -1\n", "'tiny': max_failures must be a whole number >= 0, got -1"),
    (BASE + "  checkpoint_at_end: maybe\n", "'tiny': checkpoint_at_end must be true or false, got 'maybe'"),
    (BASE + "  storage_path: elsewhere\n", "'tiny': storage_path is not read from the file; damarl train writes under"),
    ("tiny: {env: damarl/stop_on_target\n", "malformed YAML (line 2)"),
    (
        "tiny:\n\tenv: x\n",
        "malformed YAML (line 2): while scanning for the next token, found character '\\t' that cannot start any",
    ),
    (
        "a: {env: x, run: y}\n---\nb: {env: x, run: y}\n",
        "malformed YAML (line 2): expected a single document in the stream, but found another document",
    ),
    ("tiny: \x07\n", "malformed YAML: unacceptable character #x0007: special characters are not allowed"),
]


@pytest.mark.parametrize("text, needle", STRUCTURE_CASES, ids=[c[1][:40] for c in STRUCTURE_CASES])
def test_a_malformed_experiment_file_is_one_line(tmp_path, capsys, text, needle):
    (tmp_path / "bad.yaml").write_text(text)
    one_line_error(capsys, ["train", str(tmp_path / "bad.yaml"), "--storage", str(tmp_path / "r")], needle)
    assert not (tmp_path / "r").exists()


def test_an_experiment_file_that_is_not_utf8_text(tmp_path, capsys):
    (tmp_path / "latin1.yaml").write_bytes(BASE.replace("tiny:", "tiny_\xe9:").encode("latin-1"))
    one_line_error(capsys, ["train", str(tmp_path / "latin1.yaml")], "latin1.yaml: not UTF-8 text (byte 5 is 0xe9)")
    (tmp_path / "binary.yaml").write_bytes(bytes(range(256)))
    one_line_error(capsys, ["train", str(tmp_path / "binary.yaml")], "binary.yaml: not UTF-8 text (byte 128 is 0x80)")


OVERRIDE_CASES = [
    (["--set", "env_config.num_agents.x=1"], "bad override 'env_config.num_agents.x': env_config.num_agents is 2, not"),
    (["--set", "action_delay.agent_0=1"], "bad override 'action_delay.agent_0': action_delay is 1, not a mapping"),
    (["--set", "env_config..num_agents=3"], "bad override 'env_config..num_agents': an empty part between dots"),
    (["--set", "config.=3"], "bad override '': an empty part between dots"),
    (["--set", "env_config=3"], "experiment 'tiny': env_config must be a mapping, got 3"),
    (["--set", "env_config=[num_agents, 2]"], "env_config must be a mapping, got ['num_agents', 2]"),
]


@pytest.mark.parametrize("extra, needle", OVERRIDE_CASES, ids=[" ".join(c[0]) for c in OVERRIDE_CASES])
def test_an_override_whose_key_runs_into_a_value_is_one_line(tmp_path, capsys, extra, needle):
    (tmp_path / "tiny.yaml").write_text(BASE)
    one_line_error(capsys, ["train", str(tmp_path / "tiny.yaml"), "--storage", str(tmp_path / "r"), *extra], needle)
    assert not (tmp_path / "r").exists()


def test_an_empty_config_takes_overrides(tmp_path, capsys):
    (tmp_path / "bare.yaml").write_text(BASE.split("  config:")[0] + "  config:\n")
    one_line_error(capsys, ["train", str(tmp_path / "bare.yaml"), "--set", "gamma=7"], "gamma must be a number")


# -- user env modules ---------------------------------------------------------------------------------
USER_MODULES = {
    "env_syntax_error": (
        "class Env(:\n",
        "env 'env_syntax_error:Env': importing 'env_syntax_error' raised SyntaxError: ",
    ),
    "env_raises_at_import": (
        "raise RuntimeError('no licence server')\n",
        "importing 'env_raises_at_import' raised RuntimeError: no licence server",
    ),
    "env_exits_at_import": ("import sys\nsys.exit(3)\n", "importing 'env_exits_at_import' raised SystemExit: 3"),
    "env_missing_dependency": (
        "import no_such_dependency_xyz\n",
        "cannot import 'env_missing_dependency' (No module named 'no_such_dependency_xyz')",
    ),
    "env_ctor_key_error": (
        "from tests.probe_env import ProbeEnv\n\nclass Env(ProbeEnv):\n    def __init__(self, config=None):\n"
        "        raise KeyError('port')\n",
        "experiment 'tiny': env 'env_ctor_key_error:Env' with env_config {'num_agents': 2, 'max_steps': 8} failed to "
        "build: KeyError: 'port'",
    ),
    "env_ctor_os_error": (
        "class Env:\n    def __init__(self, config=None):\n        raise OSError('simulator not running')\n",
        "env 'env_ctor_os_error:Env' with env_config {'num_agents': 2, 'max_steps': 8} failed to build: OSError: "
        "simulator not running",
    ),
    "env_ctor_value_error": (
        "class Env:\n    def __init__(self, config=None):\n        raise ValueError('num_agents must be odd')\n",
        "env 'env_ctor_value_error:Env' with env_config {'num_agents': 2, 'max_steps': 8}: num_agents must be odd",
    ),
    "env_no_agents": (
        "from tests.probe_env import ProbeEnv\n\nclass Env(ProbeEnv):\n    def __init__(self, config=None):\n"
        "        super().__init__({'kinds': {}})\n",
        "experiment 'tiny': env 'env_no_agents:Env' has no agents (its possible_agents and agents are empty)",
    ),
}


@pytest.mark.parametrize("module", USER_MODULES)
def test_a_user_env_module_that_fails_is_one_line_naming_it(tmp_path, capsys, monkeypatch, module):
    source, needle = USER_MODULES[module]
    (tmp_path / f"{module}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "path", list(sys.path))  # cli.main may add the current directory
    (tmp_path / "tiny.yaml").write_text(BASE.replace("damarl/stop_on_target", f"{module}:Env"))
    one_line_error(capsys, ["train", str(tmp_path / "tiny.yaml"), "--storage", str(tmp_path / "r")], needle)
    assert not (tmp_path / "r").exists()
    sys.modules.pop(module, None)


# -- output paths, seeds and labels of evaluate / crossplay / robustness -------------------------------
OUTPUT_CASES = [
    (["evaluate", "CKPT", "--json", "{tmp}/a_dir"], "--json {tmp}/a_dir: {tmp}/a_dir is a directory, not a file"),
    (["evaluate", "CKPT", "--json", "{tmp}/a_file/e.json"], "{tmp}/a_file is a file, so {tmp}/a_file/e.json cannot"),
    (["evaluate", "CKPT", "--json", "{tmp}/locked/e.json"], "--json {tmp}/locked/e.json: {tmp}/locked is not writable"),
    (["evaluate", "CKPT", "--json", "{tmp}/locked_file"], "{tmp}/locked_file is not writable"),
    (["evaluate", "CKPT", "--render", "{tmp}/a_dir/x.gif/"], "{tmp}/a_dir/x.gif is a directory, not a file"),
    (["evaluate", "CKPT", "--render", "{tmp}/ep.png"], "--render {tmp}/ep.png: the episode is written as a GIF"),
    (["evaluate", "CKPT", "--seed", "-1"], "--seed must be a whole number >= 0, got -1"),
    (["crossplay", "CKPT", "CKPT", "--out", "{tmp}/a_file"], "--out {tmp}/a_file: {tmp}/a_file is a file, not a dir"),
    (["crossplay", "CKPT", "CKPT", "--out", "{tmp}/locked/x"], "--out {tmp}/locked/x: {tmp}/locked is not writable"),
    (["crossplay", "CKPT", "CKPT", "--seed", "-2"], "--seed must be a whole number >= 0, got -2"),
    (["crossplay", "CKPT", "CKPT", "--episodes", "0"], "--episodes must be >= 1, got 0"),
    (["crossplay", "CKPT", "CKPT", "--labels", "A,A"], "--labels names 'A' more than once"),
    (["robustness", "CKPT", "--out", "{tmp}/a_file/r"], "{tmp}/a_file is a file, so {tmp}/a_file/r cannot be a dir"),
    (["robustness", "CKPT", "--seed", "-1"], "--seed must be a whole number >= 0, got -1"),
    (["robustness", "CKPT", "CKPT", "--labels", "A,B,A"], "--labels has 3 names for 2 checkpoints"),
    (["robustness", "CKPT", "CKPT", "--labels", "B,B"], "--labels names 'B' more than once"),
]


@pytest.mark.parametrize("argv, needle", OUTPUT_CASES, ids=[" ".join(c[0][2:]) for c in OUTPUT_CASES])
def test_outputs_that_cannot_be_written_and_bad_seeds_are_refused_before_any_episode(
    tmp_path, capsys, monkeypatch, argv, needle
):
    """Checked before the checkpoint is even read (here it does not exist): before any episode."""
    (tmp_path / "a_dir").mkdir()
    (tmp_path / "a_dir" / "x.gif").mkdir()
    (tmp_path / "a_file").write_text("a file")
    (tmp_path / "locked").mkdir()
    (tmp_path / "locked_file").write_text("{}")
    locked = (str(tmp_path / "locked"), str(tmp_path / "locked_file"))
    access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: str(p) not in locked and access(p, mode))  # as for a user
    ckpt = str(tmp_path / "no_checkpoint_here")
    argv = [a.replace("CKPT", ckpt).replace("{tmp}", str(tmp_path)) for a in argv]
    one_line_error(capsys, argv, needle.replace("{tmp}", str(tmp_path)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_dir", "a_file", "locked", "locked_file"]


# -- damarl plot on torn or foreign trial files ---------------------------------------------------------
def plot_trial(directory: Path, params: bytes | None = None, result: bytes | None = None) -> None:
    directory.mkdir(parents=True)
    rows = [{"training_iteration": i, "env_runners": {"num_env_steps_sampled_lifetime": 100 * i,
             "episode_return_mean": -10.0 + i}} for i in (1, 2)]  # fmt: skip
    (directory / "params.json").write_bytes(params if params is not None else json.dumps({"seed": 0}).encode())
    (directory / "result.json").write_bytes(
        result if result is not None else "".join(json.dumps(r) + "\n" for r in rows).encode()
    )


def test_plot_leaves_out_trials_whose_files_cannot_be_read_naming_each(tmp_path, capsys):
    plot_trial(tmp_path / "PPO_good_0")
    plot_trial(tmp_path / "PPO_torn_params", params=b'{"seed": 0, "env_con')
    plot_trial(tmp_path / "PPO_list_params", params=b"[1, 2]")
    plot_trial(tmp_path / "PPO_latin1_params", params='{"seed": "\xe9"}'.encode("latin-1"))
    plot_trial(tmp_path / "PPO_binary_result", result=bytes(range(256)))
    plot_trial(tmp_path / "PPO_foreign_result", result=b"not json\n[1, 2]\n3\n")
    assert cli.main(["plot", str(tmp_path), "--out", str(tmp_path / "plots")]) == 0
    out, err = capsys.readouterr()
    assert "| PPO | 0 | training | 1 |" in out  # the good trial only
    warnings = err.strip().splitlines()
    assert len(warnings) == 5 and all(line.startswith("damarl plot: warning: ") for line in warnings), err
    for trial, file, why in [
        ("PPO_torn_params", "params.json", "JSONDecodeError"),
        ("PPO_list_params", "params.json", "a JSON list, not the trial's config"),
        ("PPO_latin1_params", "params.json", "UnicodeDecodeError"),
        ("PPO_binary_result", "result.json", "UnicodeDecodeError"),
        ("PPO_foreign_result", "result.json", "no result rows in it"),
    ]:
        assert any(f"{tmp_path / trial / file}: " in line and why in line for line in warnings), (trial, err)


def test_plot_with_no_readable_trial_is_one_error_after_the_warnings(tmp_path, capsys):
    plot_trial(tmp_path / "PPO_torn", params=b"{")
    assert cli.main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "params.json: unreadable (JSONDecodeError" in err[0], err
    assert err[1].startswith("damarl plot: error: no Tune trial results (params.json + result.json) under ")


# -- checkpoints: several trials, cut short, truncated; labels ------------------------------------------
def truncate(file: Path) -> Path:
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    return file


def copy_checkpoint(source: str, dest: Path, mtime: float | None = None) -> Path:
    import shutil

    shutil.copytree(source, dest)
    if mtime is not None:  # which copy is the newest
        os.utime(dest / "rllib_checkpoint.json", (mtime, mtime))
    return dest


@pytest.mark.ray
def test_evaluate_says_which_trial_it_took_and_passes_over_unusable_checkpoints(checkpoints, tmp_path, capsys):
    storage = tmp_path / "results"
    a = copy_checkpoint(checkpoints["target"], storage / "exp_a" / "DAMADDPG_a_00000" / "checkpoint_000000", 1e9)
    b = copy_checkpoint(checkpoints["target"], storage / "exp_b" / "DAMADDPG_b_00000" / "checkpoint_000000", 1e9 + 1)
    cut = copy_checkpoint(checkpoints["target"], b.parent / "checkpoint_000001", 1e9 + 2)  # a save cut short
    import shutil

    shutil.rmtree(cut / "learner_group")
    torn = copy_checkpoint(checkpoints["target"], storage / "exp_b" / "DAMADDPG_c_00000" / "checkpoint_000000", 1e9 + 3)
    torn_file = truncate(torn / "learner_group" / "learner" / "rl_module" / "agent_0" / "module_state.pkl")
    out = tmp_path / "e.json"
    assert cli.main(["evaluate", str(storage), "--episodes", "1", "--json", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3, err
    assert err[0].startswith(
        f"damarl evaluate: warning: passed over checkpoint {torn}: it has a file that is truncated"
    )
    assert err[0].endswith(f"): {torn_file}"), err
    assert err[1] == (
        f"damarl evaluate: warning: passed over checkpoint {cut}: it is incomplete (no learner_group/learner/rl_module)"
    )
    assert err[2] == (
        f"damarl evaluate: warning: {storage} holds the checkpoints of 3 trials (exp_a/DAMADDPG_a_00000, "
        "exp_b/DAMADDPG_b_00000, exp_b/DAMADDPG_c_00000); taking the newest usable one, "
        "exp_b/DAMADDPG_b_00000/checkpoint_000000 (give a trial's directory to choose)"
    )
    assert json.loads(out.read_text())["checkpoint"] == str(b)
    # One trial: its newest checkpoint, without a word.
    assert cli.main(["evaluate", str(a.parent), "--episodes", "1"]) == 0
    assert capsys.readouterr().err == ""
    one_line_error(
        capsys, ["evaluate", str(cut)], f"checkpoint {cut} is incomplete (no learner_group/learner/rl_module)"
    )


@pytest.mark.ray
@pytest.mark.parametrize(
    "file",
    [
        "class_and_ctor_args.pkl",
        "learner_group/learner/rl_module/agent_0/module_state.pkl",
        "learner_group/learner/rl_module/metadata.json",
    ],
)
def test_a_truncated_checkpoint_file_is_one_line_naming_it(checkpoints, tmp_path, capsys, file):
    ckpt = copy_checkpoint(checkpoints["target"], tmp_path / "ckpt")
    damaged = truncate(ckpt / file)
    needle = f"checkpoint {ckpt} has a file that is truncated or damaged ("
    one_line_error(capsys, ["evaluate", str(ckpt)], needle)
    one_line_error(capsys, ["robustness", str(ckpt), "--episodes", "1", "--out", str(tmp_path / "r")], str(damaged))
    # load_policies reads the same checkpoint (or one module of it) when the config is built
    for source in (ckpt, ckpt / "learner_group" / "learner" / "rl_module" / "agent_0"):
        (tmp_path / "frozen.yaml").write_text(
            BASE + f"    policies_to_train: [agent_1]\n    load_policies: {{agent_0: {source}}}\n"
        )
        if "agent_0" in file or source == ckpt:
            assert cli.main(["train", str(tmp_path / "frozen.yaml"), "--storage", str(tmp_path / "r")]) == 2
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1 and str(damaged) in err and "truncated or damaged" in err, err
    assert not (tmp_path / "r").exists()


@pytest.mark.ray
def test_robustness_labels_tell_checkpoints_of_different_trials_apart(checkpoints, tmp_path, capsys):
    one = copy_checkpoint(checkpoints["target"], tmp_path / "exp" / "DAMADDPG_x_00000" / "checkpoint_000000")
    two = copy_checkpoint(checkpoints["target"], tmp_path / "exp" / "DAMADDPG_y_00001" / "checkpoint_000000")
    args = ["--action-delay", "0", "--episodes", "1", "--out", str(tmp_path / "r")]
    assert cli.main(["robustness", str(one), str(two), *args]) == 0
    out = capsys.readouterr().out
    assert "| DAMADDPG_x_00000 |" in out and "| DAMADDPG_y_00001 |" in out and "checkpoint_000000 |" not in out


def test_checkpoint_labels_are_short_and_distinct():
    from rllib_damarl.analysis.evaluation import checkpoint_labels

    assert checkpoint_labels(["/r/e/T1/checkpoint_000000", "/r/e/T2/checkpoint_000000"]) == ["T1", "T2"]
    assert checkpoint_labels(["/r/e/T/checkpoint_000000", "/r/e/T/checkpoint_000001"]) == [
        "T/checkpoint_000000",
        "T/checkpoint_000001",
    ]
    assert checkpoint_labels(["/r/a/dama", "/r/b/dama", "/x/ma"]) == ["a/dama", "b/dama", "ma"]
    assert checkpoint_labels(["/r/a/dama", "/r/a/dama/"]) == ["dama", "dama"]  # one checkpoint, one name


# -- --resume of what cannot be resumed -----------------------------------------------------------------
def crafted_checkpoint(directory: Path) -> Path:
    """The files of an algorithm checkpoint, whole (what --resume checks before Ray starts)."""
    (directory / "learner_group" / "learner" / "rl_module").mkdir(parents=True)
    (directory / "rllib_checkpoint.json").write_text("{}")
    (directory / "class_and_ctor_args.pkl").write_bytes(pickle.dumps({"class": None}))
    (directory / "algorithm_state.pkl").write_bytes(pickle.dumps({"counters": list(range(100))}))
    return directory


def test_resume_refuses_an_experiment_without_state_and_a_truncated_last_checkpoint(tmp_path, capsys):
    (tmp_path / "tiny.yaml").write_text(BASE)
    storage = tmp_path / "results"
    trial = storage / "tiny" / "DAMADDPG_damarl_stop_on_target_0_00000"
    crafted_checkpoint(trial / "checkpoint_000000")
    (trial / "result.json").write_text("")
    argv = ["train", str(tmp_path / "tiny.yaml"), "--storage", str(storage), "--resume"]
    one_line_error(
        capsys, argv, f"--resume: {storage / 'tiny'} holds no Tune experiment state (the run ended before Tune saved it"
    )
    (storage / "tiny" / "tuner.pkl").write_bytes(pickle.dumps({}))  # what Tuner.can_restore looks for
    state = storage / "tiny" / "experiment_state-2026-12-21_10-40-54.json"
    state.write_text('{"trial_data": [["{\\"trial_id')  # as a full disk leaves it
    one_line_error(
        capsys,
        argv,
        f"--resume: Tune's experiment state {state} is truncated or damaged (Unterminated string starting at: line 1 "
        f"column 18 (char 17)), so {storage / 'tiny'} cannot be resumed (a full disk cuts such a file short)",
    )
    state.write_text('{"trial_data": []}')
    crafted_checkpoint(trial / "checkpoint_000001")
    damaged = truncate(trial / "checkpoint_000001" / "algorithm_state.pkl")
    one_line_error(
        capsys,
        argv,
        "--resume: the last checkpoint of trial DAMADDPG_damarl_stop_on_target_0_00000, checkpoint_000001, has a file "
        f"that is truncated or damaged (pickle exhausted before seeing STOP): {damaged}",
    )
    import shutil

    shutil.rmtree(trial / "checkpoint_000001")
    (trial / "checkpoint_000001").mkdir()  # a save that wrote nothing
    one_line_error(capsys, argv, "checkpoint_000001, is incomplete (no rllib_checkpoint.json, class_and_ctor_args.pkl")
    assert sorted(p.name for p in (storage / "tiny").iterdir()) == [
        "DAMADDPG_damarl_stop_on_target_0_00000",
        state.name,
        "tuner.pkl",
    ]  # nothing added


# -- a full disk under --storage ------------------------------------------------------------------------
def test_a_full_disk_is_told_apart_from_other_errors_through_their_causes():
    from ray.exceptions import RayTaskError

    full = OSError(errno.ENOSPC, "No space left on device", "/results/tiny/result.json")
    wrapped = RuntimeError("Trial failed")
    wrapped.__cause__ = full
    assert cli._no_space(full) and cli._no_space(wrapped)
    assert cli._no_space(RayTaskError("save", "OSError: [Errno 28] No space left on device: 'x'", full))
    assert not cli._no_space(OSError(errno.EACCES, "Permission denied")) and not cli._no_space(None)


@pytest.mark.ray
def test_a_full_disk_during_train_is_one_line_and_resume_adds_no_second_trial(
    ray_session, tmp_path, capsys, monkeypatch
):
    """Tune's driver writes each trial's result.json; a full disk there ends the run with one line
    naming the storage, exit 1; ``--resume`` then never starts a second trial beside the first."""
    from ray.tune.logger.json import JsonLoggerCallback

    def full(self, iteration, trial, result):
        raise OSError(errno.ENOSPC, "No space left on device", str(Path(trial.local_path) / "result.json"))

    monkeypatch.setattr(JsonLoggerCallback, "log_trial_result", full)
    yaml_file, storage = tmp_path / "tiny.yaml", tmp_path / "results"
    yaml_file.write_text(BASE)
    argv = ["train", str(yaml_file), "--storage", str(storage), "--verbose", "0"]
    assert cli.main(argv) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("damarl train")]
    assert err == [
        f"damarl train: error: no space left on device under --storage {storage}; free some space, then continue "
        f"with `damarl train {yaml_file} --resume --storage {storage}`"
    ]
    (trial,) = [p for p in (storage / "tiny").iterdir() if p.is_dir()]
    monkeypatch.undo()
    assert cli.main([*argv, "--resume"]) == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-2])
    assert summary["trial"] == trial.name and summary["iterations"] == 1 and summary["error"] is None
    assert [p for p in (storage / "tiny").iterdir() if p.is_dir()] == [trial]  # the same trial, continued


@pytest.mark.ray
def test_a_full_disk_when_a_trial_saves_its_checkpoint_is_one_line(ray_session, tmp_path, capsys):
    """In the trial's actor (Ray wraps the OSError): one line naming the storage and the trial, exit
    1; nothing it left is taken for a checkpoint."""
    from ray import tune

    from tests.full_disk import FullDiskDAMADDPG

    tune.register_trainable("FullDiskDAMADDPG", FullDiskDAMADDPG)
    yaml_file, storage = tmp_path / "tiny.yaml", tmp_path / "results"
    yaml_file.write_text(BASE.replace("run: DAMADDPG", "run: FullDiskDAMADDPG"))
    assert cli.main(["train", str(yaml_file), "--storage", str(storage), "--verbose", "0"]) == 1
    out, err = capsys.readouterr()
    (trial,) = [p for p in (storage / "tiny").iterdir() if p.is_dir()]
    assert [line for line in err.splitlines() if line.startswith("damarl train")] == [
        f"damarl train: error: no space left on device under --storage {storage} (trials {trial.name} failed on "
        f"it); free some space, then continue with `damarl train {yaml_file} --resume --storage {storage}`"
    ], err
    one_line_error(capsys, ["evaluate", str(storage)], "no algorithm checkpoint at")


def test_a_run_that_fails_on_a_full_disk_is_named_even_when_tune_fails_on_a_torn_file(tmp_path, capsys, monkeypatch):
    """A full disk also tears Tune's own files, and Tune may then fail reading one (EOFError on a
    trial's error.pkl): the free space under --storage tells it apart."""
    import collections
    import shutil

    def torn(*args):
        raise EOFError("Ran out of input")

    monkeypatch.setattr(cli, "start_local_ray", lambda *args: None)  # no Ray: the run fails at once
    monkeypatch.setattr(cli, "_run_plans", torn)
    (tmp_path / "tiny.yaml").write_text(BASE)
    argv = ["train", str(tmp_path / "tiny.yaml"), "--storage", str(tmp_path / "r")]
    with pytest.raises(EOFError):  # with space left it is not a full disk: Tune's error as it is
        cli.main(argv)
    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(2**30, 2**30 - 4096, 4096))
    assert cli.main(argv) == 1
    assert capsys.readouterr().err.strip() == (
        f"damarl train: error: no space left on device under --storage {tmp_path / 'r'}; free some space, then "
        f"continue with `damarl train {tmp_path / 'tiny.yaml'} --resume --storage {tmp_path / 'r'}`"
    )


@pytest.mark.ray
def test_a_full_disk_on_a_small_tmpfs(ray_session, tmp_path, capsys):
    """The real thing where the machine lets a test mount a tmpfs (root): train ends with one line
    naming the storage, evaluate passes over what the full disk cut short, --resume starts no second
    trial."""
    import subprocess

    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)], capture_output=True).returncode:
        pytest.skip("no tmpfs can be mounted here (needs root); the injected ENOSPC tests stand in")
    try:
        (tmp_path / "tiny.yaml").write_text(BASE.replace("training_iteration: 1", "training_iteration: 3"))
        storage = disk / "results"
        argv = ["train", str(tmp_path / "tiny.yaml"), "--storage", str(storage), "--verbose", "0"]
        assert cli.main(argv) == 1
        err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("damarl train")]
        assert len(err) == 1 and err[0].startswith(
            f"damarl train: error: no space left on device under --storage {storage}"
        )
        assert cli.main(["evaluate", str(storage), "--episodes", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1] == f"damarl evaluate: error: no algorithm checkpoint at {storage} (none below it is usable)"
        assert all(line.startswith("damarl evaluate: warning: passed over checkpoint ") for line in err[:-1]), err
        code = cli.main([*argv, "--resume"])  # the disk still full: refused, or a resume that fails on it
        err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("damarl train")]
        assert code in (1, 2) and len(err) == 1, (code, err)
        assert len([p for p in (storage / "tiny").iterdir() if p.is_dir()]) == 1  # no second trial
    finally:
        subprocess.run(["umount", str(disk)], check=False)
