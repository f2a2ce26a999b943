"""An env runner's delayed MPE sub-envs stepped with one call.

The per-env path steps each sub-env (the delayed world around an MPE env) in turn: per agent a
queue update, an action conversion, the world's physics, an observation, an audit info, then the
delay-aware observation ``x_i`` from that info. :class:`BatchedDelayedMPE` does the same for all
sub-envs at once: :class:`~rllib_damarl.delays.batched_queues.ActionQueues` (the delay queues as
arrays), :class:`~rllib_damarl.envs.mpe_batch.MPEBatch` (the physics as arrays), and ``x_i`` written
as :class:`~rllib_damarl.delays.pending_actions.Augmentation` writes it, for every sub-env in one
array. The observations, ``x_i``, rewards, flags and audit infos are bit-identical to the per-env
path (``tests/test_batched_envs.py``: random seeds, delays and all three MPE tasks).

Between resets the arrays hold the truth and the sub-env objects lag behind; :meth:`write_back`
brings sub-env i up to date (at its episode's end, for checkpoints, or before stepping it alone),
and :meth:`load` reads it after its reset. Resets stay each sub-env's own. Supported: a delayed
world (:class:`~rllib_damarl.delays.world.DelayedMultiAgentEnv`, under gymnasium's pass-through
``OrderEnforcing`` at most) around an :class:`~rllib_damarl.envs.mpe.MPEEnv` with ``fast_step``, with
whole-step action delays (constant, or random drawn per episode or per step) and no observation delays, and Box
observations;
:func:`batched_unsupported` names what stands in the way (the per-env path then steps them).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from rllib_damarl.delays.batched_queues import ActionQueues, queues_unsupported
from rllib_damarl.delays.pending_actions import Augmentation
from rllib_damarl.delays.world import DelayedMultiAgentEnv
from rllib_damarl.envs.mpe import MPEEnv
from rllib_damarl.envs.mpe_batch import MPEBatch, batch_unsupported


def _layers(sub_env: Any) -> tuple[DelayedMultiAgentEnv | None, MPEEnv | None, str | None]:
    """(the delayed world, the MPE env, None) of a sub-env, or why it is not one the batch can step."""
    env = sub_env
    if isinstance(env, gym.wrappers.OrderEnforcing):
        env = env.env
    if type(env) is not DelayedMultiAgentEnv:
        return None, None, f"a sub-env that is not a DelayedMultiAgentEnv ({type(env).__name__})"
    if type(env.env) is not MPEEnv:
        return None, None, f"a delayed env around {type(env.env).__name__}, not an MPE task"
    if not env.env.fast_step:
        return None, None, "an MPE env without fast_step"
    return env, env.env, None


def batched_unsupported(sub_envs: Sequence[Any], augmentations: Mapping[Any, Augmentation | None]) -> str | None:
    """Why :class:`BatchedDelayedMPE` cannot step these sub-envs (None: it can)."""
    layers = [_layers(e) for e in sub_envs]
    why = next((w for _, _, w in layers if w is not None), None)
    if why is not None or not layers:
        return why or "no envs"
    worlds, mpes = [w for w, _, _ in layers], [m for _, m, _ in layers]
    why = queues_unsupported(worlds) or batch_unsupported([m._mpe_step for m in mpes])
    if why is not None:
        return why
    if any(m._discrete != mpes[0]._discrete or m._box != mpes[0]._box for m in mpes[1:]):
        return "sub-envs with different action spaces"
    for aid, aug in augmentations.items():
        if aug is not None and (aug.flatten or aug.length != worlds[0].delays[aid].pending_length):
            return f"agent {aid!r}'s observation augmentation does not match its queue"
    return None


class BatchedDelayedMPE:
    """See the module docstring. ``augmentations``: agent -> its :class:`Augmentation` (None: the
    observation as it is), as the runner's :class:`~rllib_damarl.PendingActions` holds them."""

    def __init__(self, sub_envs: Sequence[Any], augmentations: Mapping[Any, Augmentation | None]):
        why = batched_unsupported(sub_envs, augmentations)
        if why is not None:
            raise ValueError(f"BatchedDelayedMPE cannot step these sub-envs: {why}")
        layers = [_layers(e) for e in sub_envs]
        self.worlds = [w for w, _, _ in layers]
        self.mpe = [m for _, m, _ in layers]
        self.queues = ActionQueues(self.worlds)
        self.batch = MPEBatch([m._mpe_step for m in self.mpe])
        self.agents = list(self.queues.agents)
        self.mpe_index = {aid: self.batch.names.index(aid) for aid in self.agents}
        first = self.mpe[0]
        self._discrete = {aid: aid in first._discrete for aid in self.agents}
        self._box = {aid: first._box[aid] for aid in self.agents}
        self._augmentations = {aid: augmentations.get(aid) for aid in self.agents}
        self._tag = first.scenario == "tag"
        self.touches = np.zeros(len(self.worlds), int)
        self.observations: dict[Any, np.ndarray] = {}  # the last step's raw observations, per agent (E, w)
        for i in range(len(self.worlds)):
            self.load(i)

    def load(self, i: int) -> None:
        """Reads sub-env i (after its reset, or as a checkpoint restored it)."""
        self.queues.load(i)
        self.batch.load(i)
        self.touches[i] = self.mpe[i].episode_touches

    def step(self, chosen: Mapping[Any, np.ndarray]) -> tuple[dict, dict, np.ndarray]:
        """Every agent's chosen actions ``(E, ...)`` -> (agent -> ``x_i`` ``(E, width)`` float32,
        agent -> rewards ``(E,)``, truncated ``(E,)``); the queues and worlds advance."""
        executed = {aid: self.queues.choose(aid, chosen[aid]) for aid in self.agents}
        obs, rewards, truncated = self.batch.step([self._env_action(aid, executed[aid]) for aid in self.batch.names])
        if self._tag:
            self.touches += self.batch.touches()
        self.observations = {aid: obs[self.mpe_index[aid]] for aid in self.agents}
        x = {aid: self._observe(aid, self.observations[aid]) for aid in self.agents}
        return x, {aid: rewards[self.mpe_index[aid]] for aid in self.agents}, truncated

    def _env_action(self, aid: Any, a: np.ndarray) -> np.ndarray:
        """What :meth:`MPEEnv._to_env_action` makes of each sub-env's executed action."""
        space = self._box[aid]
        if self._discrete[aid]:
            out = np.zeros((len(a),) + space.shape, np.float32)
            out[np.arange(len(a)), a.astype(int)] = 1.0
            return out
        return np.clip(np.asarray(a, np.float32), space.low, space.high)

    def _observe(self, aid: Any, obs: np.ndarray) -> np.ndarray:
        """``x_i`` for every sub-env, as :meth:`Augmentation.augment` writes it."""
        aug = self._augmentations[aid]
        if aug is None:
            return obs.reshape(len(obs), -1)
        actions, delays = self.queues.pending(aid)
        E = len(obs)
        parts = [obs.reshape(E, -1)]
        if aug.length:
            if self._discrete[aid]:
                hot = np.zeros((E, aug.length, aug.width), np.float32)
                rows, slots = np.meshgrid(np.arange(E), np.arange(aug.length), indexing="ij")
                hot[rows, slots, actions.astype(int)] = 1.0
                parts.append(hot.reshape(E, -1))
            else:
                parts.append(actions.reshape(E, -1).astype(np.float32))
            if aug.delay_scale is not None:
                parts.append(delays.astype(np.float32) / aug.delay_scale)
        return np.concatenate(parts, axis=1, dtype=np.float32)

    def infos(self, i: int) -> dict:
        """Sub-env i's audit infos of the last step, as its delayed world writes them."""
        return self.queues.infos(i)

    def write_back(self, i: int, ended: bool = False) -> None:
        """Sub-env i up to date: its world, its queues, its touches; ``ended``: its episode ended in
        the last step (the world then holds no queues and no agents, as after its own last step)."""
        self.batch.write_back(i)
        self.mpe[i].episode_touches = int(self.touches[i])
        world = self.worlds[i]
        if ended:
            world._channels, world.agents, world._env_done = {}, [], True
            world._all_flags = (False, True)
            self.mpe[i].agents = []
        else:
            self.queues.write_back(i)
