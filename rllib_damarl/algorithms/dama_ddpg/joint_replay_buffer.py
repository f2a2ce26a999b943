"""A time-aligned joint replay buffer: row b of every policy's batch is the same env step.

RLlib's ``MultiAgentEpisodeReplayBuffer`` samples each module independently (not aligned) or, in
its synchronized mode, drops every episode's last transition; a centralized critic needs the joint
transition ``(x_1..x_N, a_1..a_N, r_1..r_N, x'_1..x'_N)`` of one env step. This ring buffer stores
exactly that, grouped by policy: each policy keeps one slot per agent it controls, so a batch for a
policy holding ``n`` agents has columns of shape ``(B, n, ...)``.

Observations are whatever the episodes hold (the delay-augmented ones when PendingActions is on);
actions are the chosen actions in env units (Discrete as ints); ``terminateds`` marks the last step
of an agent that terminated (truncated episodes bootstrap, so they need no flag).
"""

from __future__ import annotations

from typing import Any, Hashable, Mapping, Sequence

import numpy as np
from ray.rllib.core.columns import Columns
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

COLUMNS = (Columns.OBS, Columns.ACTIONS, Columns.REWARDS, Columns.NEXT_OBS, Columns.TERMINATEDS)


class JointReplayBuffer:
    """Ring buffer of joint transitions.

    Args:
        capacity: env steps kept (the oldest are overwritten).
        agents_of_policy: policy id -> its agents, in the game's agent order.
        seed: for sampling.
    """

    def __init__(self, capacity: int, agents_of_policy: Mapping[str, Sequence[Hashable]], seed: int | None = None):
        if capacity < 1:
            raise ValueError(f"replay capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.agents_of_policy = {pid: list(agents) for pid, agents in agents_of_policy.items()}
        self.slot = {aid: (pid, i) for pid, agents in self.agents_of_policy.items() for i, aid in enumerate(agents)}
        self.size = 0
        self.pos = 0
        self.data: dict[str, dict[str, np.ndarray]] | None = None
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def _allocate(self, first: dict[Hashable, dict[str, np.ndarray]]) -> None:
        self.data = {}
        for pid, agents in self.agents_of_policy.items():
            row = first[agents[0]]
            self.data[pid] = {
                col: np.zeros((self.capacity, len(agents)) + row[col].shape[1:], dtype=row[col].dtype)
                for col in COLUMNS
            }

    def add(self, episodes: Sequence[Any]) -> int:
        """Adds every env step of the given MultiAgentEpisode chunks; returns how many.

        Raises:
            ValueError: if an agent of the game is missing from an episode chunk or did not act at
                every env step of it (the joint transition would be incomplete).
        """
        added = 0
        for ep in episodes:
            L = len(ep)
            if L == 0:
                continue
            cols: dict[Hashable, dict[str, np.ndarray]] = {}
            for aid in self.slot:
                sa = ep.agent_episodes.get(aid)
                if sa is None or len(sa) != L:
                    raise ValueError(
                        f"agent {aid!r} acted {0 if sa is None else len(sa)} times in an episode chunk of {L} "
                        "env steps; the joint replay buffer needs every agent to act at every env step"
                    )
                obs = np.asarray(sa.get_observations(slice(0, L + 1)), np.float32).reshape(L + 1, -1)
                term = np.zeros(L, bool)
                term[-1] = sa.is_terminated
                cols[aid] = {
                    Columns.OBS: obs[:-1],
                    Columns.NEXT_OBS: obs[1:],
                    Columns.ACTIONS: np.asarray(sa.get_actions(slice(0, L))),
                    Columns.REWARDS: np.asarray(sa.get_rewards(slice(0, L)), np.float32),
                    Columns.TERMINATEDS: term,
                }
            if self.data is None:
                self._allocate(cols)
            # Write in pieces so that chunks longer than the capacity wrap correctly.
            start = 0
            while start < L:
                n = min(L - start, self.capacity - self.pos)
                rows = slice(self.pos, self.pos + n)
                for aid, (pid, i) in self.slot.items():
                    for col, values in cols[aid].items():
                        self.data[pid][col][rows, i] = values[start : start + n]
                self.pos = (self.pos + n) % self.capacity
                start += n
            self.size = min(self.size + L, self.capacity)
            added += L
        return added

    def sample(self, batch_size: int) -> MultiAgentBatch:
        """B joint transitions, drawn uniformly with replacement; one index vector for all policies."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, batch_size)
        return MultiAgentBatch(
            {pid: SampleBatch({col: arr[idx] for col, arr in cols.items()}) for pid, cols in self.data.items()},
            env_steps=batch_size,
        )

    def get_state(self) -> dict:
        return {"size": self.size, "pos": self.pos, "data": self.data, "rng": self.rng.bit_generator.state}

    def set_state(self, state: dict) -> None:
        self.size, self.pos, self.data = state["size"], state["pos"], state["data"]
        self.rng.bit_generator.state = state["rng"]
