"""The random policy of every campaign cell: what a normalized score starts from.

For each distinct world of a campaign's trials (the env, its env_config and delays, with the seed
left out), every agent acts uniformly at random for :data:`EPISODES` episodes from the fixed seed
:data:`~reproduction.trials.FINAL_EVAL_SEED`, in the world a finished trial is evaluated in; the
summary (team return, each agent's return, the task metrics) is stored like a trial's
``final_eval``, so the report reads a baseline with the same ``metric()`` as a trial. One file,
``docs/data/reproduction/random_policy.json``, keyed by campaign and trial name (trials that share a
world share its numbers); ``python -m reproduction baselines`` writes it (minutes; no training).

The ``delay-models`` campaign's runs are also tested under other delays (:mod:`reproduction.delay_tests`):
its entry holds the random policy under each test delay too, keyed ``test delay:<delay>``
(:func:`test_delay_key`).
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import torch

from reproduction.records import ROOT, experiment_of, write_json
from reproduction.trials import FINAL_EVAL_SEED, TEST_DELAYS, trials
from rllib_damarl.analysis.evaluation import Trained, make_world, play, summarize
from rllib_damarl.analysis.robustness import label, parse_delays
from rllib_damarl.delays.config import DELAY_KEYWORDS
from rllib_damarl.tune import experiment_file as ef

EPISODES = 100


def baseline_path(root: Path = ROOT) -> Path:
    return root / "docs" / "data" / "reproduction" / "random_policy.json"


class RandomAgents:
    """Every agent acts uniformly at random in its action space (one generator, seeded)."""

    def __init__(self, world, seed: int):
        self.spaces = world.action_spaces
        for i, aid in enumerate(sorted(self.spaces, key=str)):
            self.spaces[aid].seed(seed + i)

    def act(self, obs, infos) -> dict:
        out = {}
        for aid in obs:
            a = self.spaces[aid].sample()
            out[aid] = int(a) if isinstance(self.spaces[aid], gym.spaces.Discrete) else a
        return out


def world_key(experiment: dict) -> str:
    """What makes two trials' worlds the same: the env, its env_config and delays (not the seed or the
    learning settings)."""
    config = experiment.get("config", {})
    keys = ("env_config", *DELAY_KEYWORDS)  # aware and observe_delay change the agents, not the world
    return json.dumps({"env": experiment.get("env"), **{k: config.get(k) for k in keys}}, sort_keys=True)


def test_delay_key(delay: str) -> str:
    """The baseline's key of a delay-models test delay (its label: ``"4"``, ``"random:0-4"``)."""
    return f"test delay:{delay}"


def _played(config, episodes: int, delay_overrides: dict | None = None) -> dict:
    world = make_world(Trained(config=config, modules=None, path=Path(".")), delay_overrides)
    try:
        return summarize(play(world, RandomAgents(world, FINAL_EVAL_SEED), episodes, FINAL_EVAL_SEED))
    finally:
        world.close()


def random_policy(campaign: str, root: Path = ROOT, episodes: int = EPISODES, log=print) -> dict[str, dict]:
    """Trial name -> the random policy's summary in that trial's world (one rollout per distinct world);
    for ``delay-models`` also :func:`test_delay_key` -> its summary under that test delay, for every agent
    (the campaign's runs share the env and its env_config, and a random policy reads no observation,
    so one world per test delay serves every run: the delay itself, not as a conservative buffer holds it)."""
    torch.set_num_threads(1)
    played: dict[str, dict] = {}
    out = {}
    for trial in trials(campaign):
        experiment = experiment_of(trial, root)
        key = world_key(experiment)
        if key not in played:
            played[key] = _played(ef.build_config(trial.experiment, experiment), episodes)
            log(
                f"{campaign}: random policy in the world of {trial.name}: team return "
                f"{played[key]['team_return']['mean']:.2f}"
            )
        out[trial.name] = played[key]
    if campaign == "delay-models":
        first = trials(campaign)[0]
        config = ef.build_config(first.experiment, experiment_of(first, root))
        for delay in parse_delays(TEST_DELAYS):
            out[test_delay_key(label(delay))] = summary = _played(config, episodes, {"action_delay": delay})
            log(f"{campaign}: random policy under test delay {label(delay)}: {summary['team_return']['mean']:.2f}")
    return out


def write_baselines(campaigns: list[str], root: Path = ROOT, episodes: int = EPISODES, log=print) -> Path:
    """Plays the random policy of every named campaign and writes them (other campaigns' entries kept)."""
    path = baseline_path(root)
    data = json.loads(path.read_text()) if path.is_file() else {}
    data.update({c: random_policy(c, root, episodes, log) for c in campaigns})
    data = {
        "episodes": episodes,
        "seed": FINAL_EVAL_SEED,
        **{k: v for k, v in sorted(data.items()) if k not in ("episodes", "seed")},
    }
    return write_json(path, data)


def load_baselines(campaign: str, root: Path = ROOT) -> dict[str, dict]:
    """Trial name -> the random policy's ``final_eval``-like summary ({} if none was played)."""
    path = baseline_path(root)
    return json.loads(path.read_text()).get(campaign, {}) if path.is_file() else {}


def as_record(trial_name: str, summary: dict) -> dict:
    """A baseline as a report record (what ``metric()`` reads)."""
    return {"trial": {"name": trial_name}, "final_eval": summary}
