"""benchmarks/trial_profile.py sorts py-spy samples by the functions on their stacks: every function
it names must exist (a rename would silently move time to another row), and the first match wins."""

from __future__ import annotations

import gzip
import importlib.util
import subprocess
import sys
from pathlib import Path

from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

from rllib_damarl.algorithms.dama_ddpg import JointEnvRunner, JointReplayBuffer
from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_learner import DAMADDPGTorchLearner
from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_rl_module import DAMADDPGTorchRLModule
from rllib_damarl.delays.world import DelayedMultiAgentEnv
from rllib_damarl.envs.intersection import IntersectionEnv
from rllib_damarl.envs.mpe import MPEEnv

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "trial_profile.py"
spec = importlib.util.spec_from_file_location("trial_profile", SCRIPT)
trial_profile = importlib.util.module_from_spec(spec)
spec.loader.exec_module(trial_profile)

CLASSES = {
    c.__name__: c
    for c in (
        Algorithm,
        MultiAgentEnvRunner,
        JointEnvRunner,
        JointReplayBuffer,
        DAMADDPGTorchLearner,
        DAMADDPGTorchRLModule,
        DelayedMultiAgentEnv,
        IntersectionEnv,
        MPEEnv,
    )
}


def test_every_function_it_names_exists():
    for _, marks in trial_profile.CATEGORIES:
        for mark in marks:
            cls, method = mark.split(".")
            assert callable(getattr(CLASSES[cls], method, None)), mark


def frame(name: str) -> str:
    return f"{name} (some/file.py:1)"


def test_the_first_matching_category_wins_and_helper_threads_are_left_out():
    update = [
        frame("Algorithm.step"),
        frame("DAMADDPGTorchLearner.joint_update"),
        frame("DAMADDPGTorchLearner.compute_gradients"),
    ]
    env = [
        frame("Algorithm.step"),
        frame("JointEnvRunner._sample"),
        frame("DelayedMultiAgentEnv.step"),
        frame("MPEEnv.step"),
    ]
    assert trial_profile.classify(update) == "update: backward"
    assert trial_profile.classify(env) == "sampling: the env's own step"
    assert trial_profile.classify(env[:3]) == "sampling: the delayed env wrapper"
    assert trial_profile.classify([frame("main")]) == trial_profile.OTHER
    assert trial_profile.classify([frame("Thread._bootstrap"), frame("Condition.wait")]) is None
    raw = ";".join(update) + " 3\n" + ";".join(env) + " 1\n" + frame("Thread._bootstrap") + " 5\n"
    counts, total = trial_profile.summarize(raw)
    assert total == 4 and counts == {"update: backward": 3, "sampling: the env's own step": 1}


def test_it_prints_the_shares_of_a_saved_profile(tmp_path):
    raw = ";".join([frame("Algorithm.step"), frame("JointEnvRunner._act")]) + " 1\n" + frame("main") + " 3\n"
    saved = tmp_path / "stacks.txt.gz"
    saved.write_bytes(gzip.compress(raw.encode()))
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--raw", str(saved)], capture_output=True, text=True, check=True
    ).stdout
    assert "4 main-thread samples" in out
    assert "| sampling: actor forwards, exploration | 25.0% |" in out
    assert "| outside training iterations | 75.0% |" in out
