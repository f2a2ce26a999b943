"""The action queues of many delayed worlds at once: whole-step action delays as arrays.

For an agent whose action delay is ``k`` whole steps within an episode (a constant delay, or a
random one drawn per episode) and no observation delay, each world
(:class:`~rllib_damarl.delays.world.DelayedMultiAgentEnv`) keeps the last ``L`` chosen actions
(``L`` the queue's fixed length: ``k``, or the model's largest delay; initial actions at reset) and
executes the one chosen ``k`` steps ago as the new one joins: the queue of the module docstring of
:mod:`rllib_damarl.delays.world`. :class:`ActionQueues` holds these queues of E worlds as arrays
``(E, L, ...)`` (and the delays each pending action was sent with, ``(E, L)``, and each world's
episode delay ``k``, ``(E,)``), so one call chooses for all worlds: the same executed actions and the
same pending actions, oldest first, as each world's own channel (``tests/test_batched_envs.py``).

A random delay drawn per step (:class:`~rllib_damarl.RandomDelay` ``per="step"``) is drawn from each
world's own stream, as the world draws it (one Python call per world and agent); the actions in
flight are a window ``(E, H + 1, ...)`` of the last ``H + 1`` chosen actions with the step each
arrives at (``H`` the model's largest delay: an action chosen longer ago has arrived), and each world
executes the newest arrived action, kept until a newer one arrives (older late arrivals are dropped):
the rule of :mod:`rllib_damarl.delays.models`.

:meth:`load` reads world i's queues (after its reset: its random draws are the world's own),
:meth:`write_back` writes them into it. Fractional delays and observation delays stay with the worlds
themselves (:func:`queues_unsupported` names them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rllib_damarl.delays.config import AgentDelay
from rllib_damarl.delays.keys import ACTION_DELAY, EXECUTED_ACTION, PENDING_ACTIONS, PENDING_DELAYS
from rllib_damarl.delays.world import DelayedMultiAgentEnv


def queues_unsupported(worlds: Sequence[DelayedMultiAgentEnv]) -> str | None:
    """Why :class:`ActionQueues` cannot hold these worlds' queues (None: it can)."""
    if not worlds:
        return "no envs"
    first = worlds[0]
    for aid, d in first.delays.items():
        if d.fraction:
            return f"agent {aid!r} has a fractional delay"
        if d.observation_steps:
            return f"agent {aid!r} has an observation delay"

    def key(w: DelayedMultiAgentEnv) -> dict:
        return {aid: (d.pending_length, d.model if d.random else d.whole_steps) for aid, d in w.delays.items()}

    if any(key(w) != key(first) for w in worlds[1:]):
        return "sub-envs with different delays"
    return None


_NEVER = np.iinfo(np.int64).max  # the arrival step of an empty slot of the window in flight


class _Queue:
    """One agent's queues in E worlds: chosen actions ``(E, L, ...)``, their delays ``(E, L)``, and
    each world's delay in this episode ``(E,)`` (per step: the delay of its latest chosen action).
    Per-step random delays also keep the window in flight (``flight``: the last ``W`` chosen actions,
    ``(E, W, ...)``, newest last; ``due``: the step each arrives at, ``(E, W)``), the newest arrived
    action each world executes (``latched``, ``(E, ...)``) with the step it was chosen at
    (``latched_at``), and each world's draws (its channel's)."""

    __slots__ = (
        "length", "whole", "actions", "delays", "chosen", "executed", "per_step", "flight", "due", "latched",
        "latched_at", "draws",
    )  # fmt: skip

    def __init__(self, delay: AgentDelay, n_worlds: int, shape: tuple, dtype: np.dtype):
        self.length = delay.pending_length
        self.whole = np.full(n_worlds, delay.whole_steps, int)
        self.actions = np.zeros((n_worlds, self.length) + shape, dtype)
        self.delays = np.zeros((n_worlds, self.length), int)
        self.chosen = np.zeros(n_worlds, int)
        self.executed: np.ndarray | None = None
        self.per_step = delay.random and delay.model.per == "step"
        if self.per_step:
            window = delay.model.high + 1
            self.flight = np.zeros((n_worlds, window) + shape, dtype)
            self.due = np.full((n_worlds, window), _NEVER, np.int64)
            self.latched = np.zeros((n_worlds,) + shape, dtype)
            self.latched_at = np.full(n_worlds, -1, int)
            self.draws: list = [None] * n_worlds


def _frozen(a: Any) -> Any:
    """A read-only copy of one pending action (an array, or for Discrete actions a numpy scalar), as
    the per-env world hands it out."""
    a = a.copy()
    if isinstance(a, np.ndarray):
        a.flags.writeable = False
    return a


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
            d, space = first.delays[aid], first.action_spaces[aid]  # the dtype of the actions the world executes
            shape = np.asarray(d.initial_action).shape
            self._queues[aid] = _Queue(d, len(self.worlds), shape, space.dtype)

    def _with_channels(self, i: int) -> list[tuple[_Queue, Any]]:
        """(this agent's queues, world i's channel of that agent) for every agent world i still has
        a channel for (an ended episode's world dropped its channels)."""
        channels = self.worlds[i]._channels
        return [(q, channels[aid]) for aid, q in self._queues.items() if aid in channels]

    def load(self, i: int) -> None:
        """Reads world i's queues (after its reset, or as a checkpoint left it)."""
        for q, ch in self._with_channels(i):
            if q.length:
                q.actions[i] = np.stack([np.asarray(a, q.actions.dtype) for a in ch.history])
                q.delays[i] = list(ch.sent_delays)
            q.whole[i] = ch.whole
            q.chosen[i] = ch.chosen
            if q.per_step:
                q.whole[i], q.draws[i] = ch.delay, ch.draws
                latched_at, latched = ch.latched
                q.latched_at[i], q.latched[i] = latched_at, np.asarray(latched, q.latched.dtype)
                window = q.due.shape[1]
                q.due[i] = _NEVER
                for chosen_at, due, a in ch.in_flight:  # slot W - 1 holds the action chosen last
                    slot = window - ch.chosen + chosen_at
                    q.flight[i, slot], q.due[i, slot] = np.asarray(a, q.flight.dtype), due

    def choose(self, aid: Any, u: np.ndarray) -> np.ndarray:
        """Every world's chosen action ``u[i]`` for agent ``aid`` joins its queue; the executed
        actions (the oldest pending ones; ``u`` itself without a delay)."""
        q = self._queues[aid]
        u = np.asarray(u, q.actions.dtype)
        if q.per_step:
            return self._choose_per_step(q, u)
        if q.length == 0:
            executed = u.copy()
        else:  # the action chosen ``whole`` steps ago (u itself where a world's delay is 0)
            rows = np.arange(len(u))
            oldest = q.actions[rows, np.maximum(q.length - q.whole, 0).clip(max=q.length - 1)]
            now = (q.whole == 0).reshape((-1,) + (1,) * (u.ndim - 1))
            executed = np.where(now, u, oldest)
            q.actions[:, :-1] = q.actions[:, 1:]
            q.actions[:, -1] = u
            q.delays[:, :-1] = q.delays[:, 1:]
            q.delays[:, -1] = q.whole
        q.chosen += 1
        q.executed = executed
        return executed

    @staticmethod
    def _choose_per_step(q: _Queue, u: np.ndarray) -> np.ndarray:
        """Per-step random delays: each world draws ``u[i]``'s delay from its own stream; the executed
        action is the newest arrived one (kept until a newer one arrives)."""
        t = q.chosen
        delay = np.array([draws.at(int(ti)) for draws, ti in zip(q.draws, t)], int)
        q.flight[:, :-1], q.due[:, :-1] = q.flight[:, 1:], q.due[:, 1:]
        q.flight[:, -1], q.due[:, -1] = u, t + delay
        arrived = q.due <= t[:, None]
        window = arrived.shape[1]
        newest = window - 1 - np.argmax(arrived[:, ::-1], axis=1)  # the last arrived slot
        chosen_at = t - (window - 1 - newest)
        take = np.nonzero(arrived.any(axis=1) & (chosen_at > q.latched_at))[0]
        q.latched[take], q.latched_at[take] = q.flight[take, newest[take]], chosen_at[take]
        if q.length:
            q.actions[:, :-1], q.delays[:, :-1] = q.actions[:, 1:], q.delays[:, 1:]
            q.actions[:, -1], q.delays[:, -1] = u, delay
        q.whole = delay
        q.chosen = t + 1
        q.executed = q.latched.copy()
        return q.executed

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
                ACTION_DELAY: int(q.whole[i]),
                PENDING_ACTIONS: tuple(_frozen(a) for a in q.actions[i]),  # copies: choose() shifts q.actions
                PENDING_DELAYS: tuple(int(d) for d in q.delays[i]),
            }
        return out

    def write_back(self, i: int) -> None:
        """World i's channels get these queues (for its checkpoint, or to step it on its own)."""
        for q, ch in self._with_channels(i):
            for slot in range(q.length):
                ch.history.append(_frozen(q.actions[i, slot]))
                ch.sent_delays.append(int(q.delays[i, slot]))
            ch.chosen = int(q.chosen[i])
            if q.per_step:
                window, t = q.due.shape[1], ch.chosen
                ch.delay = int(q.whole[i])
                ch.latched = (int(q.latched_at[i]), _frozen(q.latched[i]))
                ch.in_flight = [  # chosen, not arrived: (chosen at, arrives at, action), oldest first
                    (t - window + slot, int(q.due[i, slot]), _frozen(q.flight[i, slot]))
                    for slot in range(window)
                    if t - 1 < q.due[i, slot] < _NEVER
                ]
