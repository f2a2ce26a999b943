"""Short seeded runs whose numbers a refactor must not change (not a timing).

Only the public API (``from rllib_damarl import ...``) and the ``damarl`` CLI are used, so the same
script runs on both sides of a change that moves modules; compare the two JSON files bit for bit:

    python benchmarks/seeded_runs.py --out /tmp/before.json   # at the commit before
    python benchmarks/seeded_runs.py --out /tmp/after.json    # at the commit after
    cmp /tmp/before.json /tmp/after.json

Runs (each from a fixed seed, one process, ``num_env_runners=0``):

* ``dama_ddpg_spread``: DAMA-DDPG on navigation with per-agent delays (one agent delay-unaware),
  3,000 env steps: the training return of every iteration, a digest of every weight, then
  ``damarl evaluate`` on its checkpoint (5 greedy episodes).
* ``dama_ddpg_tag_random``: predator-prey, MA predators with a per-step random delay, a delay-aware
  prey with a decentralized critic and ``observe_delay``, TD3's additions: 2,000 env steps.
* ``ppo_speaker_listener``: ``with_delays(PPOConfig())`` with an observation delay: one iteration.
* ``intersection_env``: the delayed intersection stepped with seeded random actions (observations,
  rewards and audit infos digested).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes())
    return h.hexdigest()[:16]


def weights_digest(algo) -> dict:
    out = {}
    for pid, state in sorted(algo.learner_group.get_weights().items()):
        out[pid] = digest(*(np.asarray(v) for _, v in sorted(state.items())))
    return out


def train(config, steps: int) -> tuple[list, object]:
    algo = config.build_algo()
    returns = []
    while True:
        result = algo.train()
        runners = result["env_runners"]
        returns.append(round(float(runners.get("episode_return_mean", float("nan"))), 10))
        if runners["num_env_steps_sampled_lifetime"] >= steps:
            return returns, algo


def dama_ddpg_spread(tmp: Path) -> dict:
    from rllib_damarl import DAMADDPGConfig, with_delays

    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": 3, "dt": 0.1})
        .multi_agent(
            policies={"agent_0", "agent_1", "agent_2"}, policy_mapping_fn=lambda agent_id, *args, **kwargs: agent_id
        )
        .env_runners(num_env_runners=0, num_envs_per_env_runner=2)
        .training(
            train_batch_size_per_learner=64, num_steps_sampled_before_learning_starts=300, env_steps_per_update=50
        )
        .reporting(min_sample_timesteps_per_iteration=500)
        .debugging(seed=3)
    )
    config = with_delays(
        config,
        action_delay={"agent_0": 1, "agent_1": 2, "agent_2": 0},
        aware={"agent_0": True, "agent_1": True, "agent_2": False},
    )
    returns, algo = train(config, 3000)
    weights = weights_digest(algo)
    checkpoint = algo.save_to_path(str(tmp / "spread"))
    algo.stop()
    out = tmp / "eval.json"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "rllib_damarl",
            "evaluate",
            str(checkpoint),
            "--episodes",
            "5",
            "--seed",
            "7",
            "--json",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    evaluated = json.loads(out.read_text())
    return {"returns": returns, "weights": weights, "evaluate_team_return": evaluated["team_return"]}


def dama_ddpg_tag_random(tmp: Path) -> dict:
    from rllib_damarl import DAMADDPGConfig, RandomDelay, with_delays

    def mapping(agent_id, *args, **kwargs):
        return "predator" if agent_id.startswith("adversary") else "prey"

    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_tag", env_config={"dt": 0.2})
        .multi_agent(policies={"predator", "prey"}, policy_mapping_fn=mapping)
        .rl_module(algorithm_config_overrides_per_module={"prey": DAMADDPGConfig.overrides(centralized_critic=False)})
        .env_runners(num_env_runners=0, num_envs_per_env_runner=2)
        .training(
            train_batch_size_per_learner=32,
            num_steps_sampled_before_learning_starts=200,
            env_steps_per_update=50,
            twin_q=True,
            target_action_noise=0.2,
        )
        .reporting(min_sample_timesteps_per_iteration=400)
        .debugging(seed=5)
    )
    config = with_delays(
        config,
        action_delay={"predator": RandomDelay(0, 3, per="step"), "prey": 1},
        aware={"predator": False, "prey": True},
        observe_delay={"prey": True},
    )
    returns, algo = train(config, 2000)
    weights = weights_digest(algo)
    algo.stop()
    return {"returns": returns, "weights": weights}


def ppo_speaker_listener(tmp: Path) -> dict:
    from ray.rllib.algorithms.ppo import PPOConfig

    from rllib_damarl import with_delays

    def mapping(agent_id, *args, **kwargs):
        return agent_id

    config = (
        PPOConfig()
        .environment("damarl/mpe_speaker_listener", env_config={"continuous_actions": False})
        .multi_agent(policies={"listener_0", "speaker_0"}, policy_mapping_fn=mapping)
        .env_runners(num_env_runners=0)
        .training(train_batch_size_per_learner=200, minibatch_size=50, num_epochs=2)
        .debugging(seed=11)
    )
    config = with_delays(config, action_delay=2, observation_delay={"listener_0": 1})
    algo = config.build_algo()
    result = algo.train()
    weights = weights_digest(algo)
    algo.stop()
    return {
        "return": round(float(result["env_runners"].get("episode_return_mean", float("nan"))), 10),
        "weights": weights,
    }


def intersection_env(tmp: Path) -> dict:
    from rllib_damarl import DelayedMultiAgentEnv
    from rllib_damarl.envs.intersection import IntersectionEnv

    env = DelayedMultiAgentEnv(IntersectionEnv({}), action_delay_s=0.4, observation_delay=1)
    obs, infos = env.reset(seed=4)
    rng = np.random.default_rng(4)
    parts = [v for _, v in sorted(obs.items())]
    for _ in range(30):
        actions = {a: rng.uniform(env.action_spaces[a].low, env.action_spaces[a].high).astype(np.float32) for a in obs}
        obs, rewards, terms, truncs, infos = env.step(actions)
        parts += [v for _, v in sorted(obs.items())] + [v for _, v in sorted(rewards.items())]
        parts += [np.asarray(infos[a].get("executed_action", 0.0)).ravel() for a in sorted(infos) if a in obs]
        if terms.get("__all__") or truncs.get("__all__"):
            obs, infos = env.reset(seed=5)
    return {"digest": digest(*[np.ravel(p) for p in parts])}


RUNS = {f.__name__: f for f in (dama_ddpg_spread, dama_ddpg_tag_random, ppo_speaker_listener, intersection_env)}


def main() -> None:
    if os.environ.get("PYTHONHASHSEED") != "0":  # RLlib keeps PPO's policies in a set: their order, and so
        os.environ["PYTHONHASHSEED"] = "0"  # which initial weights each gets, follows the hash seed
        os.execv(sys.executable, [sys.executable, *sys.argv])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--only", nargs="*", choices=sorted(RUNS), help="these runs only")
    args = p.parse_args()
    import ray
    import torch

    torch.set_num_threads(1)
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            out = {name: RUNS[name](Path(tmp)) for name in (args.only or RUNS)}
    finally:
        ray.shutdown()
    Path(args.out).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(json.dumps(out, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
