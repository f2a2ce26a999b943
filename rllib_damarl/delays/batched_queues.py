"""The action queues of many delayed worlds at once: constant whole-step action delays as arrays.

For an agent with a constant action delay of ``k`` whole steps and no observation delay, each world
(:class:`~rllib_damarl.delays.world.DelayedMultiAgentEnv`) keeps the last ``k`` chosen actions
(``k`` copies of the initial action at reset) and executes the oldest as the new one joins: the
queue of the module docstring of :mod:`rllib_damarl.delays.world`. :class:`ActionQueues` holds
these queues of E worlds as arrays ``(E, k, ...)`` (and the delays each pending action was sent
with, ``(E, k)``), so one call chooses for all worlds: the same executed actions and the same
pending actions, oldest first, as each world's own channel (``tests/test_batched_envs.py``).
:meth:`load` reads world i's queues (after its reset), :meth:`write_back` writes them into it.
Random delays, fractional delays and observation delays stay with the worlds themselves
(:func:`queues_unsupported` names them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rllib_damarl.delays.keys import ACTION_DELAY, EXECUTED_ACTION, PENDING_ACTIONS, PENDING_DELAYS
from rllib_damarl.delays.world import DelayedMultiAgentEnv


def queues_unsupported(worlds: Sequence[DelayedMultiAgentEnv]) -> str | None:
    """Why :class:`ActionQueues` cannot hold these worlds' queues (None: it can)."""
    if not worlds:
        return "no envs"
    first = worlds[0]
    for aid, d in first.delays.items():
        if d.random:
            return f"agent {aid!r} has a random delay"
        if d.fraction:
            return f"agent {aid!r} has a fractional delay"
        if d.observation_steps:
            return f"agent {aid!r} has an observation delay"
    key = {aid: (d.whole_steps, d.pending_length) for aid, d in first.delays.items()}
    if any({aid: (d.whole_steps, d.pending_length) for aid, d in w.delays.items()} != key for w in worlds[1:]):
        return "sub-envs with different delays"
    return None


class _Queue:
    """One agent's queues in E worlds: chosen actions ``(E, k, ...)`` and their delays ``(E, k)``."""

    __slots__ = ("k", "actions", "delays", "chosen", "executed")

    def __init__(self, k: int, n_worlds: int, shape: tuple, dtype: np.dtype):
        self.k = k
        self.actions = np.zeros((n_worlds, k) + shape, dtype)
        self.delays = np.zeros((n_worlds, k), int)
        self.chosen = np.zeros(n_worlds, int)
        self.executed: np.ndarray | None = None


class ActionQueues:
    """The queues of E worlds' agents (see the module docstring); agents in ``worlds[0]``'s order."""

    def __init__(self, worlds: Sequence[DelayedMultiAgentEnv]):
        why = queues_unsupported(worlds)
        if why is not None:
            raise ValueError(f"ActionQueues cannot hold these worlds' queues: {why}")
        self.worlds = list(worlds)
        first = self.worlds[0]
        self.agents = list(first.possible_agents)
        self._queues: dict[Any, _Queue] = {}
        for aid in self.agents:
            space = first.action_spaces[aid]  # the dtype of the actions the world executes
            shape = np.asarray(first.delays[aid].initial_action).shape
            self._queues[aid] = _Queue(first.delays[aid].whole_steps, len(self.worlds), shape, space.dtype)

    def load(self, i: int) -> None:
        """Reads world i's queues (after its reset, or as a checkpoint left it)."""
        channels = self.worlds[i]._channels
        for aid, q in self._queues.items():
            ch = channels.get(aid)
            if ch is None:  # the episode ended: the world dropped its channels
                continue
            if q.k:
                q.actions[i] = np.stack([np.asarray(a, q.actions.dtype) for a in ch.history])
                q.delays[i] = list(ch.sent_delays)
            q.chosen[i] = ch.chosen

    def choose(self, aid: Any, u: np.ndarray) -> np.ndarray:
        """Every world's chosen action ``u[i]`` for agent ``aid`` joins its queue; the executed
        actions (the oldest pending ones; ``u`` itself without a delay)."""
        q = self._queues[aid]
        u = np.asarray(u, q.actions.dtype)
        if q.k == 0:
            executed = u.copy()
        else:
            executed = q.actions[:, 0].copy()
            q.actions[:, :-1] = q.actions[:, 1:]
            q.actions[:, -1] = u
            q.delays[:, :-1] = q.delays[:, 1:]
            q.delays[:, -1] = q.k
        q.chosen += 1
        q.executed = executed
        return executed

    def pending(self, aid: Any) -> tuple[np.ndarray, np.ndarray]:
        """(pending actions ``(E, k, ...)``, their delays ``(E, k)``), oldest first."""
        q = self._queues[aid]
        return q.actions, q.delays

    def infos(self, i: int) -> dict:
        """World i's audit infos after a step (``executed_action``, ``action_delay``,
        ``pending_actions``, ``pending_delays``), as its own step writes them."""
        out = {}
        for aid, q in self._queues.items():
            out[aid] = {
                EXECUTED_ACTION: q.executed[i],
                ACTION_DELAY: q.k,
                PENDING_ACTIONS: tuple(q.actions[i]),
                PENDING_DELAYS: tuple(int(d) for d in q.delays[i]),
            }
        return out

    def write_back(self, i: int) -> None:
        """World i's channels get these queues (for its checkpoint, or to step it on its own)."""
        channels = self.worlds[i]._channels
        for aid, q in self._queues.items():
            ch = channels.get(aid)
            if ch is None:  # the episode ended: the world dropped its channels
                continue
            for slot in range(q.k):
                a = q.actions[i, slot].copy()  # an array, or for Discrete actions a numpy scalar
                if isinstance(a, np.ndarray):
                    a.flags.writeable = False
                ch.history.append(a)
                ch.sent_delays.append(int(q.delays[i, slot]))
            ch.chosen = int(q.chosen[i])
