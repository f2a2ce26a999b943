"""Single-agent envs in the delayed world: a gymnasium env as a one-agent MultiAgentEnv (agent
``"agent"``), and the delayed world as a gymnasium env again for single-agent RLlib configs.

``with_delays`` on a single-agent config (SAC or PPO on ``Pendulum-v1``, say) makes
``config.env`` the registered ``"damarl/delayed_single"``: a :class:`DelayedSingleAgentEnv` around
a :class:`~rllib_damarl.DelayedMultiAgentEnv` around :class:`SingleAgentAsMultiAgent` around the
user's env, so the delay semantics are the multi-agent world's, with one agent. The
:class:`~rllib_damarl.PendingActions` connector augments single-agent episodes the same way.
On a multi-agent config (DAMA-DDPG) a single-agent env is a one-agent game.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.rllib.utils.annotations import override

from rllib_damarl.delays.keys import AGENT
from rllib_damarl.delays.world import DelayedMultiAgentEnv


class SingleAgentAsMultiAgent(MultiAgentEnv):
    """A gymnasium env as a MultiAgentEnv with the one agent :data:`AGENT`."""

    def __init__(self, env: gym.Env):
        super().__init__()
        self.env = env
        self.possible_agents = self.agents = [AGENT]
        self.observation_spaces = {AGENT: env.observation_space}
        self.action_spaces = {AGENT: env.action_space}
        spec = getattr(env, "spec", None)
        self.max_episode_steps = getattr(spec, "max_episode_steps", None)  # checked against the delays
        self.dt = getattr(env.unwrapped, "dt", None)
        self.render_mode = getattr(env, "render_mode", None)

    @override(MultiAgentEnv)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return {AGENT: obs}, {AGENT: info}

    @override(MultiAgentEnv)
    def step(self, action_dict: Mapping[Any, Any]):
        obs, reward, terminated, truncated, info = self.env.step(action_dict[AGENT])
        return (
            {AGENT: obs},
            {AGENT: reward},
            {AGENT: terminated, "__all__": terminated},
            {AGENT: truncated, "__all__": truncated},
            {AGENT: info},
        )

    @override(MultiAgentEnv)
    def render(self):
        return self.env.render()

    @override(MultiAgentEnv)
    def close(self):
        self.env.close()


class DelayedSingleAgentEnv(gym.Env):
    """The delayed world of a one-agent game as a gymnasium env (what single-agent RLlib configs
    sample from); ``info["pending_actions"]`` and the other audit keys are the agent's."""

    def __init__(self, world: DelayedMultiAgentEnv):
        if list(world.possible_agents) != [AGENT]:
            raise ValueError(f"DelayedSingleAgentEnv needs a one-agent world, got agents {world.possible_agents}")
        self.env = world  # found by PendingActions.for_env through the wrapper chain
        self.observation_space = world.observation_spaces[AGENT]
        self.action_space = world.action_spaces[AGENT]
        self.render_mode = getattr(world.env, "render_mode", None)  # the one-agent game's

    @override(gym.Env)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs[AGENT], infos[AGENT]

    @override(gym.Env)
    def step(self, action):
        obs, rewards, terminateds, truncateds, infos = self.env.step({AGENT: action})
        return (
            obs[AGENT],
            rewards[AGENT],
            bool(terminateds["__all__"]),
            bool(truncateds["__all__"]),
            infos.get(AGENT, {}),
        )

    @override(gym.Env)
    def render(self):
        return self.env.render()

    @override(gym.Env)
    def close(self):
        self.env.close()
