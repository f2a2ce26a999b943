"""A small recording MultiAgentEnv for testing the delayed world against a reference."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv


def encode(space: gym.Space, a) -> np.ndarray:
    if isinstance(space, gym.spaces.Discrete):
        v = np.zeros(space.n, np.float32)
        v[int(a)] = 1.0
        return v
    return np.asarray(a, np.float32).reshape(-1)


class ProbeEnv(MultiAgentEnv):
    """Agents with Box or Discrete actions; each observation is ``[t, encoding of the action just
    executed]``, each reward ``10 * t + sum(encoding)`` (so both reveal what was executed).

    ``kinds``: agent -> ("box", dim) | ("discrete", n); ``ends``: agent -> step at which it
    terminates (else all truncate at ``horizon``); ``appears``: agent -> step at which it first
    observes (default 0).
    """

    def __init__(self, config=None):
        super().__init__()
        config = dict(config or {})
        self.kinds = config.get("kinds", {"a": ("box", 2), "b": ("discrete", 3)})
        self.horizon = int(config.get("horizon", 6))
        self.ends = dict(config.get("ends", {}))
        self.appears = dict(config.get("appears", {}))
        self.possible_agents = sorted(self.kinds)
        self.action_spaces = {}
        for aid, (kind, n) in self.kinds.items():
            if kind == "box":
                self.action_spaces[aid] = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
            else:
                self.action_spaces[aid] = gym.spaces.Discrete(n)
        self.observation_spaces = {
            aid: gym.spaces.Box(-np.inf, np.inf, (1 + encode(sp, sp.sample()).size,), np.float32)
            for aid, sp in self.action_spaces.items()
        }

    def _obs(self, aid, executed=None):
        sp = self.action_spaces[aid]
        enc = np.zeros_like(encode(sp, sp.sample())) if executed is None else encode(sp, executed)
        return np.concatenate([[float(self.t)], enc]).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        self.t = 0
        self.alive = [a for a in self.possible_agents if self.appears.get(a, 0) == 0]
        self.log = {a: {"obs": [], "rew": [], "executed": [], "flags": []} for a in self.possible_agents}
        obs = {a: self._obs(a) for a in self.alive}
        for a, o in obs.items():
            self.log[a]["obs"].append(o)
        self.agents = list(self.alive)
        return obs, {a: {"t": 0} for a in self.alive}

    def step(self, action_dict):
        assert set(action_dict) == set(self.alive), (sorted(action_dict), self.alive)
        self.t += 1
        obs, rew, term, trunc, info = {}, {}, {}, {}, {}
        for a in self.alive:
            u = action_dict[a]
            self.log[a]["executed"].append(np.array(u, copy=True))
            o = self._obs(a, u)
            r = float(10 * self.t + encode(self.action_spaces[a], u).sum())
            te = self.ends.get(a) == self.t
            tr = self.t >= self.horizon and not te
            obs[a], rew[a], term[a], trunc[a], info[a] = o, r, te, tr, {"t": self.t}
            self.log[a]["obs"].append(o)
            self.log[a]["rew"].append(r)
            self.log[a]["flags"].append((te, tr))
        self.alive = [a for a in self.alive if not (term[a] or trunc[a])]
        for a in self.possible_agents:
            if self.appears.get(a, 0) == self.t and self.t > 0 and self.t < self.horizon:
                obs[a] = self._obs(a)
                info[a] = {"t": self.t}
                self.log[a]["obs"].append(obs[a])
                self.alive.append(a)
        term["__all__"] = trunc["__all__"] = False
        if not self.alive:
            ended_now = [a for a in term if a != "__all__"]
            term["__all__"] = all(term[a] for a in ended_now)
            trunc["__all__"] = not term["__all__"]
        self.agents = list(self.alive)
        return obs, rew, term, trunc, info
