"""The user's ways in: tuned-example YAMLs, the damarl command (train, evaluate, crossplay, plot)
and its error paths."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rllib_damarl import DAMADDPGConfig, cli, with_delays
from rllib_damarl.tune import experiment_file as ef
from rllib_damarl.tune import tuned_examples

ROOT = Path(__file__).resolve().parents[1]
TUNED = sorted(tuned_examples.DIRECTORY.glob("*.yaml"))


def test_there_are_tuned_examples():
    names = {p.name for p in TUNED}
    assert {
        "quickstart.yaml",
        "fig4_cooperative_tasks.yaml",
        "fig5_delay_sensitivity.yaml",
        "table2_predator_prey.yaml",
    } <= names


@pytest.mark.parametrize("path", TUNED, ids=[p.name for p in TUNED])
def test_every_tuned_example_loads_and_builds_its_config(path):
    text = path.read_text()
    assert text.startswith("#") and "Expected result" in text and "Run time on 2 CPUs" in text
    for name, exp in ef.load(path).items():
        config = ef.build_config(name, exp)
        assert config.env == "damarl/delayed" and exp["stop"]
        assert config.policies


def test_pattern_policy_mapping_and_overrides_without_code():
    exp = ef.load(tuned_examples.path_of("predator_dama_vs_prey_ddpg"))["predator-dama-vs-prey-ddpg"]
    config = ef.build_config("x", exp)
    assert config.policy_mapping_fn("adversary_2", None) == "predator"
    assert config.policy_mapping_fn("agent_0", None) == "prey"
    assert config.get_config_for_module("prey").centralized_critic is False
    assert config.get_config_for_module("predator").centralized_critic is True
    assert config.env_config["aware"] == {"predator": True, "prey": False}
    assert config.env_config["delays"]["action_delay_s"] == 0.4


def write(tmp_path, text, name="exp.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


TINY = """
tiny:
  env: damarl/stop_on_target
  run: DAMADDPG
  stop: {training_iteration: 2}
  config:
    num_env_runners: 0
    env_config: {num_agents: 2, max_steps: 8}
    action_delay: {grid_search: [0, 2]}
    num_envs_per_env_runner: 2
    rollout_fragment_length: 8
    train_batch_size_per_learner: 32
    num_steps_sampled_before_learning_starts: 64
    env_steps_per_update: 8
    replay_buffer_capacity: 2000
    min_sample_timesteps_per_iteration: 128
    evaluation_interval: 1
    evaluation_duration: 3
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
    seed: 0
"""


@pytest.mark.ray
def test_train_sweep_then_evaluate_then_plot(ray_session, tmp_path, capsys):
    storage = tmp_path / "results"
    assert cli.main(["train", write(tmp_path, TINY), "--storage", str(storage), "--verbose", "0"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    assert len(rows) == 2 and all(r["error"] is None and r["checkpoint"] for r in rows)
    assert all(
        r["trial"].startswith("DAMADDPG_damarl_stop_on_target_") for r in rows
    )  # the user's env, not damarl/delayed
    relative = os.path.relpath(rows[0]["checkpoint"])  # relative paths work too
    assert cli.main(["evaluate", relative, "--episodes", "3", "--json", str(tmp_path / "e.json")]) == 0
    result = json.loads((tmp_path / "e.json").read_text())
    assert result["episodes"] == 3 and "team_return" in result
    # Robustness: the same checkpoint under another action delay.
    assert cli.main(["evaluate", rows[1]["checkpoint"], "--episodes", "2", "--action-delay", "3"]) == 0
    assert cli.main(["plot", str(storage / "tiny"), "--out", str(tmp_path / "plots")]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "plots" / "learning_curves.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "delay_sensitivity.png").is_file()
    assert "| DAMA | 0 | greedy | 1 |" in out and "| DAMA | 2 | greedy | 1 |" in out


@pytest.mark.ray
def test_quickstart_trains_through_the_cli(ray_session, tmp_path):
    args = [
        "train",
        "quickstart",
        "--storage",
        str(tmp_path),
        "--verbose",
        "0",
        "--stop",
        "training_iteration=1",
        "--set",
        "min_sample_timesteps_per_iteration=500",
        "--set",
        "evaluation_interval=1",
        "--set",
        "evaluation_duration=2",
        "--set",
        "train_batch_size_per_learner=64",
        "--set",
        "num_steps_sampled_before_learning_starts=200",
    ]
    assert cli.main(args) == 0
    assert list(tmp_path.glob("spread-dama-quickstart/*/checkpoint_*"))


MODULE_ENV_YAML = """\
mine:
  env: rllib_damarl.envs.stop_on_target:StopOnTargetEnv
  run: DAMADDPG
  stop: {training_iteration: 1}
  config:
    action_delay: 1
    num_steps_sampled_before_learning_starts: 100
    train_batch_size_per_learner: 32
    min_sample_timesteps_per_iteration: 200
"""


@pytest.mark.ray
def test_a_yaml_names_its_env_as_module_and_class(ray_session, tmp_path, capsys):
    code = cli.main(["train", write(tmp_path, MODULE_ENV_YAML), "--storage", str(tmp_path / "out"), "--verbose", "0"])
    assert code == 0
    trial = json.loads(capsys.readouterr().out.splitlines()[-2])
    assert trial["trial"].startswith("DAMADDPG_rllib_damarl.envs.stop_on_target_StopOnTargetEnv_")
    assert cli.main(["evaluate", trial["checkpoint"], "--episodes", "1"]) == 0


def test_examples_lists_every_shipped_tuned_example(capsys):
    assert cli.main(["examples"]) == 0
    out = capsys.readouterr().out
    for name in tuned_examples.names():
        assert name in out and ef.load(name)  # loadable by name, as `damarl train NAME` does
    assert "spread-dama-quickstart" in out and tuned_examples.summary("quickstart").startswith("Quickstart")


def test_tuned_examples_live_at_the_top_level_and_ship_as_package_data():
    assert tuned_examples.DIRECTORY == ROOT / "tuned_examples"  # in a checkout: the one copy
    text = (ROOT / "pyproject.toml").read_text()
    assert (
        '"rllib_damarl.tuned_examples" = "tuned_examples"' in text
        and '"rllib_damarl.tuned_examples" = ["*.yaml"]' in text
    )
    assert not (ROOT / "rllib_damarl" / "tuned_examples").exists()  # no second copy


def tag_checkpoint(tmp_path, name, centralized, aware):
    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_tag", env_config={"dt": 0.2})
        .multi_agent(
            policies={"predator", "prey"},
            policy_mapping_fn=ef.PolicyMapping({"adversary_*": "predator", "agent_*": "prey"}),
        )
        .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
        .training(
            centralized_critic=centralized,
            train_batch_size_per_learner=32,
            num_steps_sampled_before_learning_starts=50,
            replay_buffer_capacity=1000,
        )
        .reporting(min_sample_timesteps_per_iteration=100)
    )
    algo = with_delays(cfg, action_delay_s=0.4, aware=aware).build_algo()
    try:
        algo.train()
        return algo.save_to_path(str(tmp_path / name))
    finally:
        algo.stop()


@pytest.mark.ray
def test_crossplay_prints_and_writes_the_touches_matrix(ray_session, tmp_path, capsys):
    dama = tag_checkpoint(tmp_path, "dama", True, True)
    ddpg = tag_checkpoint(tmp_path, "ddpg", False, False)
    code = cli.main(["crossplay", dama, ddpg, "--labels", "DAMA,DDPG", "--episodes", "2", "--out", str(tmp_path / "x")])
    assert code == 0
    out = capsys.readouterr().out
    assert "touches_per_episode" in out and "| DAMA |" in out and "| DDPG |" in out
    csv = (tmp_path / "x" / "crossplay.csv").read_text().splitlines()
    assert csv[0] == "predators,prey,mean,std" and len(csv) == 5


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "rllib_damarl", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    "yaml_text,needle",
    [
        ("x:\n  env: damarl/nope\n  run: DAMADDPG\n  stop: {training_iteration: 1}\n", "unknown env 'damarl/nope'"),
        (
            "x:\n  env: damarl/mpe_spread\n  run: NoSuchAlgo\n  stop: {training_iteration: 1}\n",
            "unknown algorithm 'NoSuchAlgo'",
        ),
        (
            "x:\n  env: damarl/mpe_spread\n  run: DAMADDPG\n  stop: {training_iteration: 1}\n"
            "  config: {bogus_key: 1}\n",
            "unknown config key(s) ['bogus_key']",
        ),
        ("x: [unclosed\n", "malformed YAML"),
        (
            "x:\n  env: damarl/mpe_spread\n  run: DAMADDPG\n  stop: {training_iteration: 1}\n"
            "  config: {action_delay: -1}\n",
            "agent 'agent_0'",
        ),
    ],
)
def test_train_errors_are_one_line_and_exit_2(tmp_path, yaml_text, needle):
    proc = run_cli("train", write(tmp_path, yaml_text))
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_bad_override_missing_file_and_missing_checkpoint(tmp_path, capsys):
    """The same one-line errors in-process (the subprocess test above checks what reaches stderr)."""
    quick = "quickstart"
    for args, needle in (
        (["train", quick, "--set", "no_equals_sign"], "bad override 'no_equals_sign'"),
        (["train", str(tmp_path / "missing.yaml")], "no such file"),
        (["evaluate", str(tmp_path / "nowhere")], "no algorithm checkpoint"),
        (["crossplay", str(tmp_path / "a"), str(tmp_path / "b")], "no algorithm checkpoint"),
        (["plot", str(tmp_path / "nothing")], "no such results directory"),
    ):
        assert cli.main(args) == 2, args
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.ray
def test_examples_run_shortened(ray_session, tmp_path):
    import importlib.util

    def load(name):
        spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    ret = load("dama_ddpg_own_env").main(["--env-steps", "3000"])
    assert ret == ret  # finite (not NaN)
    result = load("ppo_with_delays").main(["--iterations", "1"])
    assert result["env_runners"]["num_env_steps_sampled"] > 0
    results = load("tune_delay_sweep").main(["--env-steps", "300", "--delays", "0,1", "--storage", str(tmp_path)])
    assert len(results) == 4 and not results.errors


@pytest.mark.ray
def test_robustness_curves_under_constant_and_random_test_delays(ray_session, tmp_path, capsys):
    dama = tag_checkpoint(tmp_path, "dama", True, True)  # trained at 2 steps (0.4 s at dt 0.2)
    ma = tag_checkpoint(tmp_path, "ma", True, False)
    code = cli.main(
        [
            "robustness",
            dama,
            ma,
            "--labels",
            "DAMA,MA",
            "--action-delay",
            "0..3",
            "--action-delay",
            "random:0-4",
            "--episodes",
            "2",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "| checkpoint | 0 | 1 | 2 | 3 | random:0-4 |" in out and "| DAMA |" in out and "| MA |" in out
    rows = (tmp_path / "r" / "robustness.csv").read_text().splitlines()
    assert rows[0] == "checkpoint,test_delay,mean,ci_low,ci_high,std" and len(rows) == 1 + 2 * 5
    assert (tmp_path / "r" / "robustness.png").is_file()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--action-delay", "abc"], "bad test delay 'abc'"),
        (["--action-delay", "4..2"], "4..2"),
        (["--episodes", "0"], "--episodes must be >= 1"),
        (["--labels", "A,B"], "--labels has 2 names for 1 checkpoints"),
    ],
)
def test_robustness_errors(tmp_path, capsys, args, message):
    assert cli.main(["robustness", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err


INTERRUPTIBLE = (
    TINY.replace("stop: {training_iteration: 2}", "stop: {training_iteration: 5}")
    .replace("action_delay: {grid_search: [0, 2]}", "action_delay: 1")
    .replace("evaluation_interval: 1", "evaluation_interval: 2")
    .replace("min_sample_timesteps_per_iteration: 128", "min_sample_timesteps_per_iteration: 1024")
)  # seconds per iteration


@pytest.mark.ray
@pytest.mark.parametrize("signal_name, exit_code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_ctrl_c_checkpoints_and_resume_continues_without_duplicated_iterations(tmp_path, signal_name, exit_code):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) saves a checkpoint of the running
    trial and exits 130; SIGTERM to the process (as a scheduler, ``timeout`` or a container stop sends
    it) the same, exit 143; --resume continues it from there to the stop condition."""
    import signal
    import time

    yaml_file, storage = write(tmp_path, INTERRUPTIBLE), tmp_path / "results"
    args = [sys.executable, "-m", "rllib_damarl", "train", yaml_file, "--storage", str(storage)]
    with open(tmp_path / "out1.txt", "w") as out:
        proc = subprocess.Popen(args, stdout=out, stderr=subprocess.PIPE, text=True, start_new_session=True)
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            lines = (tmp_path / "out1.txt").read_text().splitlines()
            if any(line.split()[1:2] == ["2"] for line in lines if line.endswith(tuple("0123456789"))):
                break
            time.sleep(0.5)
        if signal_name == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=240)
    assert proc.returncode == exit_code, err
    assert "--resume" in err.splitlines()[-1]
    table = [line.split() for line in (tmp_path / "out1.txt").read_text().splitlines() if line[:5].isalnum()]
    iterations = {int(cols[1]): cols for cols in table if len(cols) == 6}
    stopped_at = max(iterations)
    assert 2 <= stopped_at < 5
    assert iterations[1][4] == "-" and iterations[2][4] != "-"  # greedy return only where it evaluated (every 2nd)
    trial_dir = next((storage / "tiny").glob("DAMADDPG_*"))
    assert list(trial_dir.glob("checkpoint_*"))  # the checkpoint taken on Ctrl-C

    proc = subprocess.run(args + ["--resume", "--verbose", "0"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.splitlines()[-2])
    assert summary["iterations"] == 5 and summary["trial"] == trial_dir.name
    logged = [json.loads(line)["training_iteration"] for line in (trial_dir / "result.json").read_text().splitlines()]
    assert logged == [1, 2, 3, 4, 5]  # continued after the checkpoint: no iteration logged twice


@pytest.mark.ray
def test_show_config_prints_the_settings_that_differ_from_the_defaults(ray_session, tmp_path, capsys):
    assert (
        cli.main(
            [
                "train",
                write(tmp_path, TINY),
                "--show-config",
                "--verbose",
                "0",
                "--storage",
                str(tmp_path / "r"),
                "--set",
                "action_delay=1",
                "--stop",
                "training_iteration=1",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "tiny: settings other than DAMADDPGConfig's defaults"
    assert "  train_batch_size_per_learner: 32" in out and "  seed: 0" in out
    assert not any(line.startswith("  gamma:") for line in out)  # a default, not printed


def test_the_first_signal_is_graceful_and_named_a_second_one_quits(capsys):
    """Within handling_signals: the first SIGTERM (or Ctrl-C) asks for checkpoints and says which
    signal quits at once; the second one raises KeyboardInterrupt. A pickled Interruption (Tune keeps
    it in its experiment state) comes back unrequested."""
    import os
    import pickle
    import signal

    from rllib_damarl.tune.callbacks import Interruption

    interruption = Interruption()
    with interruption.handling_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        assert interruption.requested and interruption.signal == signal.SIGTERM
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
    err = capsys.readouterr().err
    assert "interrupted (SIGTERM)" in err and "SIGTERM again to quit now" in err
    restored = pickle.loads(pickle.dumps(interruption))
    assert not restored.requested and restored.signal is None
