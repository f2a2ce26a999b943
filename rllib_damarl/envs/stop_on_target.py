"""``damarl/stop_on_target``: a minimal cooperative task where delay awareness matters.

Each agent i drives a point on a line towards its own target. It observes only its offset
``e_i = g_i - x_i``; its Box(-1, 1) action is a velocity command, ``x_i += step_size * a_i``; its
reward after each step is ``-|e_i|``. Offsets start in U(-1, 1); episodes are truncated after
``max_steps`` steps.

Without delay one step suffices to stop on the target. Through an action delay of k steps the
k actions already in flight move the point before the new one does: an agent that sees them (the
pending actions) can cancel exactly what is still coming, ``a = (e - step_size * sum(pending)) /
step_size``, and stops on the target after the k uncontrollable steps; a delay-unaware agent sees
only e and must hedge, overshooting or creeping. So a delay-aware learner (DAMA) should beat a
delay-unaware one (MA) by a clear margin for k >= 2 -- the CI learning test checks exactly that.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.rllib.utils.annotations import override

from rllib_damarl.delays.spaces import seed_action_spaces


class StopOnTargetEnv(MultiAgentEnv):
    def __init__(self, config: Mapping[str, Any] | None = None):
        super().__init__()
        config = dict(config or {})
        unknown = set(config) - {"num_agents", "max_steps", "step_size"}
        if unknown:
            raise ValueError(
                f"unknown env_config keys {sorted(unknown)} for damarl/stop_on_target; "
                "it takes num_agents, max_steps, step_size"
            )
        self.num_agents_ = int(config.get("num_agents", 2))
        self.max_episode_steps = int(config.get("max_steps", 16))
        self.step_size = float(config.get("step_size", 0.5))
        if self.num_agents_ < 1 or self.max_episode_steps < 1 or self.step_size <= 0:
            raise ValueError("num_agents and max_steps must be >= 1 and step_size > 0")
        self.possible_agents = [f"agent_{i}" for i in range(self.num_agents_)]
        self.agents = []
        self.observation_spaces = {a: gym.spaces.Box(-np.inf, np.inf, (1,), np.float32) for a in self.possible_agents}
        self.action_spaces = {a: gym.spaces.Box(-1.0, 1.0, (1,), np.float32) for a in self.possible_agents}
        self._rng = np.random.default_rng()

    def _obs(self):
        return {a: np.array([self.offset[i]], np.float32) for i, a in enumerate(self.possible_agents)}

    @override(MultiAgentEnv)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            seed_action_spaces(self.action_spaces, self.possible_agents, seed)
        self.t = 0
        self.offset = self._rng.uniform(-1.0, 1.0, self.num_agents_)
        self.agents = list(self.possible_agents)
        return self._obs(), {a: {} for a in self.agents}

    @override(MultiAgentEnv)
    def step(self, action_dict: Mapping[str, Any]):
        for i, a in enumerate(self.possible_agents):
            u = float(np.clip(np.asarray(action_dict[a]).reshape(-1)[0], -1.0, 1.0))
            self.offset[i] -= self.step_size * u
        self.t += 1
        done = self.t >= self.max_episode_steps
        rewards = {a: -abs(float(self.offset[i])) for i, a in enumerate(self.possible_agents)}
        flags = {a: False for a in self.possible_agents}
        truncs = {a: done for a in self.possible_agents}
        self.agents = [] if done else list(self.possible_agents)
        return self._obs(), rewards, {**flags, "__all__": False}, {**truncs, "__all__": done}, {}
