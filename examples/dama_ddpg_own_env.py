"""(a) DAMA-DDPG on your own MultiAgentEnv.

A two-agent "meet in the middle" game written here from scratch: each agent moves on a line and both
are rewarded for being close to each other. Agent "a" acts through a 2-step delay, agent "b" through
none; both see their pending actions (DAMA).

    .venv/bin/python examples/dama_ddpg_own_env.py [--env-steps 30000]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv


class MeetEnv(MultiAgentEnv):
    """Two points on a line; Box(-1, 1) velocity actions; shared reward -|x_a - x_b|; 20 steps."""

    def __init__(self, config=None):
        super().__init__()
        self.possible_agents = ["a", "b"]
        self.observation_spaces = {i: gym.spaces.Box(-np.inf, np.inf, (2,), np.float32) for i in self.possible_agents}
        self.action_spaces = {i: gym.spaces.Box(-1.0, 1.0, (1,), np.float32) for i in self.possible_agents}
        self.rng = np.random.default_rng()

    def _obs(self):
        return {
            "a": np.array([self.x[0], self.x[1] - self.x[0]], np.float32),
            "b": np.array([self.x[1], self.x[0] - self.x[1]], np.float32),
        }

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.t, self.x = 0, self.rng.uniform(-1, 1, 2)
        self.agents = list(self.possible_agents)
        return self._obs(), {}

    def step(self, actions):
        self.x = self.x + 0.2 * np.array([float(actions["a"][0]), float(actions["b"][0])])
        self.t += 1
        r = -abs(float(self.x[0] - self.x[1]))
        done = self.t >= 20
        return (self._obs(), {"a": r, "b": r}, {"__all__": False}, {"a": done, "b": done, "__all__": done}, {})


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=30000)
    args = parser.parse_args(argv)

    import ray

    from rllib_damarl import DAMADDPGConfig, with_delays

    config = (
        DAMADDPGConfig()
        .environment(MeetEnv)
        .multi_agent(policies={"a", "b"}, policy_mapping_fn=lambda agent_id, *a, **kw: agent_id)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=4, rollout_fragment_length=20)
        .training(
            actor_lr=1e-3,
            critic_lr=1e-3,
            train_batch_size_per_learner=256,
            env_steps_per_update=4,
            num_steps_sampled_before_learning_starts=1000,
            exploration_anneal_timesteps=args.env_steps,
        )
        .reporting(min_sample_timesteps_per_iteration=2000)
    )
    config = with_delays(config, action_delay={"a": 2, "b": 0})
    ray.init(num_cpus=2, include_dashboard=False, configure_logging=False, ignore_reinit_error=True)
    algo = config.build_algo()
    steps = 0
    while steps < args.env_steps:
        result = algo.train()
        steps = int(result["env_runners"]["num_env_steps_sampled_lifetime"])
        print(f"env steps {steps:6d}  team return {result['env_runners']['episode_return_mean']:7.2f}")
    algo.stop()
    return result["env_runners"]["episode_return_mean"]


if __name__ == "__main__":
    main()
