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

from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import numpy as np
from ray.rllib.core.columns import Columns
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

COLUMNS = (Columns.OBS, Columns.ACTIONS, Columns.REWARDS, Columns.NEXT_OBS, Columns.TERMINATEDS)


class JointSamples:
    """Time-aligned joint transitions as arrays, what :class:`JointEnvRunner` returns from ``sample()``.

    ``columns[policy_id][column]`` has shape ``(rows, agents of the policy, ...)`` for the columns
    OBS, ACTIONS, REWARDS, NEXT_OBS and TERMINATEDS; row r of every policy is the same env step.
    Like a list of episodes it reports ``env_steps()`` and ``agent_steps()`` (RLlib's evaluation
    and sampling loops count with them).
    """

    __slots__ = ("columns", "num_rows", "num_agent_steps")

    def __init__(self, columns: dict[str, dict[str, np.ndarray]], num_rows: int, num_agent_steps: int):
        self.columns, self.num_rows, self.num_agent_steps = columns, int(num_rows), int(num_agent_steps)

    def __len__(self) -> int:
        return self.num_rows

    def env_steps(self) -> int:
        return self.num_rows

    def agent_steps(self) -> int:
        return self.num_agent_steps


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
        self.size = 0
        self.pos = 0
        self.data: dict[str, dict[str, np.ndarray]] | None = None
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, samples: Sequence[Any]) -> int:
        """Adds every env step of the given :class:`JointSamples` or MultiAgentEpisode chunks (the
        two sampling paths' outputs, in order); returns how many.

        Raises:
            ValueError: if an agent of the game is missing from an episode chunk or did not act at
                every env step of it (the joint transition would be incomplete), or if an
                observation, next observation, action or reward is not finite (NaN or inf: the
                losses would turn NaN); the message names the agent, the step and the field.
        """
        added = 0
        for sample in samples:
            columns = sample.columns if isinstance(sample, JointSamples) else self._episode_columns(sample)
            n = len(sample)
            if n:
                self._check_finite(columns)
                self._write(columns, n)
                added += n
        return added

    def _check_finite(self, columns: dict[str, dict[str, np.ndarray]]) -> None:
        for pid, cols in columns.items():
            for col in (Columns.OBS, Columns.NEXT_OBS, Columns.ACTIONS, Columns.REWARDS):
                values = cols[col]
                if values.dtype.kind != "f" or np.isfinite(values).all():
                    continue
                bad = ~np.isfinite(values.reshape(values.shape[0], values.shape[1], -1)).all(axis=2)
                row, slot = (int(i[0]) for i in np.nonzero(bad))
                raise ValueError(
                    f"agent {self.agents_of_policy[pid][slot]!r} (policy {pid!r}): a non-finite {col} "
                    f"({np.asarray(values[row, slot]).tolist()}) at env step {row} of a sampled chunk; "
                    "the joint replay buffer "
                    "refuses it (the losses would turn NaN): check the env's rewards and observations"
                )

    def _episode_columns(self, ep: Any) -> dict[str, dict[str, np.ndarray]]:
        """A MultiAgentEpisode chunk as joint columns ``(L, agents of the policy, ...)``."""
        L = len(ep)
        out: dict[str, dict[str, np.ndarray]] = {}
        for pid, agents in self.agents_of_policy.items():
            per_agent = []
            for aid in agents:
                sa = ep.agent_episodes.get(aid)
                if sa is None or len(sa) != L:
                    raise ValueError(
                        f"agent {aid!r} acted {0 if sa is None else len(sa)} times in an episode chunk of {L} "
                        "env steps; the joint replay buffer needs every agent to act at every env step"
                    )
                obs = np.asarray(sa.get_observations(slice(0, L + 1)), np.float32).reshape(L + 1, -1)
                term = np.zeros(L, bool)
                term[-1] = sa.is_terminated
                per_agent.append(
                    {
                        Columns.OBS: obs[:-1],
                        Columns.NEXT_OBS: obs[1:],
                        Columns.ACTIONS: np.asarray(sa.get_actions(slice(0, L))),
                        Columns.REWARDS: np.asarray(sa.get_rewards(slice(0, L)), np.float32),
                        Columns.TERMINATEDS: term,
                    }
                )
            out[pid] = {col: np.stack([a[col] for a in per_agent], axis=1) for col in COLUMNS}
        return out

    def _write(self, columns: dict[str, dict[str, np.ndarray]], n: int) -> None:
        """Writes n joint rows, in pieces so that more rows than the capacity wrap correctly."""
        if self.data is None:
            self.data = {
                pid: {col: np.zeros((self.capacity,) + arr.shape[1:], dtype=arr.dtype) for col, arr in cols.items()}
                for pid, cols in columns.items()
            }
        start = 0
        while start < n:
            k = min(n - start, self.capacity - self.pos)
            for pid, cols in columns.items():
                for col, values in cols.items():
                    self.data[pid][col][self.pos : self.pos + k] = values[start : start + k]
            self.pos = (self.pos + k) % self.capacity
            start += k
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int) -> MultiAgentBatch:
        """B joint transitions, drawn uniformly with replacement; one index vector for all policies."""
        return MultiAgentBatch(
            {pid: SampleBatch(cols) for pid, cols in self.sample_columns(batch_size).items()}, env_steps=batch_size
        )

    def sample_columns(self, batch_size: int) -> dict[str, dict[str, np.ndarray]]:
        """As :meth:`sample` (the same draw), as plain arrays: policy id -> column -> ``(B, agents, ...)``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, batch_size)
        return {pid: {col: arr[idx] for col, arr in cols.items()} for pid, cols in self.data.items()}

    def get_state(self) -> dict:
        """The filled rows only (a buffer not yet full saves no empty capacity), the write position
        and the sampling generator."""
        data = (
            None
            if self.data is None
            else {pid: {col: arr[: self.size] for col, arr in cols.items()} for pid, cols in self.data.items()}
        )
        return {"size": self.size, "pos": self.pos, "data": data, "rng": self.rng.bit_generator.state}

    def set_state(self, state: dict) -> None:
        size, data = int(state["size"]), state["data"]
        if size > self.capacity:
            raise ValueError(
                f"the saved replay buffer holds {size} rows, more than this buffer's capacity "
                f"{self.capacity} (replay_buffer_capacity must be at least the saved run's)"
            )
        self.data = (
            None
            if data is None
            else {
                pid: {col: np.zeros((self.capacity,) + arr.shape[1:], arr.dtype) for col, arr in cols.items()}
                for pid, cols in data.items()
            }
        )
        for pid, cols in (data or {}).items():
            for col, arr in cols.items():
                self.data[pid][col][:size] = arr[:size]
        self.size, self.pos = size, int(state["pos"])
        self.rng.bit_generator.state = state["rng"]
