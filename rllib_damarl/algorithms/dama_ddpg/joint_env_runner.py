"""DAMA-DDPG's lean sampling path: an EnvRunner that returns time-aligned joint transitions.

RLlib's :class:`MultiAgentEnvRunner` records every step of every agent in a ``MultiAgentEpisode``
(per-agent lookback buffers, a connector pass over the episodes, per-agent metrics), and the joint
replay buffer then takes the episodes apart again into joint rows. :class:`JointEnvRunner` (a
``MultiAgentEnvRunner`` subclass: the same envs, RLModule, connectors, weight sync, state,
metrics and fault tolerance) replaces only the sampling loop. Per vector step it

1. builds, per policy, one batch of the current observations of all agents that share it, across
   all sub-envs, and runs one actor forward (exploring or greedy; uniform random actions in
   warm-up, from each agent's action space);
2. steps each sub-env (the delayed env of ``with_delays``) with the env-unit actions (clipped
   into the bounds with ``clip_actions``, as the standard path does);
3. augments each new observation with :meth:`PendingActions.augment_from_info`, the code the
   standard path's connector runs, and records the joint row ``(x, a, r, x', terminated)``;
4. at an episode's end, logs RLlib's episode metrics and calls ``on_episode_end``.

It returns a :class:`JointSamples` (arrays ``(rows, agents of the policy, ...)`` per policy) that
the joint replay buffer writes as they are.

Same data as the standard path. The loop follows :class:`MultiAgentEnvRunner`'s schedule: the
first reset seeds sub-env i with ``seed + i`` (and evaluation resets with that seed every call,
as RLlib does), a sub-env that ended resets on the next vector step instead of stepping
(gymnasium's "next_step" autoreset), exploration gets RLlib's ``t``, one forward batch per policy
lists the sub-envs in order and within each its agents in game order, and the rows come out in
the order the standard path's episode chunks land in the buffer (episodes that ended, in the order
they ended, then the ongoing ones by sub-env). So for one seed both paths fill the replay buffer
with the same rows in the same order (tested), and train identically.

Supported: what DAMA-DDPG needs (every agent acts at every env step, Box observations), the
:class:`PendingActions` connector (via :func:`~rllib_damarl.with_delays`) and RLlib's default
connector pieces; other env-to-module or module-to-env pieces raise an error that names the
switch to the standard path: ``config.env_runners(env_runner_cls=MultiAgentEnvRunner)``.
Callbacks: ``on_episode_start`` / ``on_episode_step`` / ``on_episode_end`` receive an
:class:`EpisodeSummary` (length, returns, flags, the sub-env is ``env.envs[env_index]``) instead
of a ``MultiAgentEpisode``; ``on_episode_step`` is only called when a callback defines it.
"""

from __future__ import annotations

import logging
import time
import uuid
from typing import Any

import numpy as np
import torch
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.callbacks.utils import make_callback
from ray.rllib.core.columns import Columns
from ray.rllib.env.env_runner import NUM_ENV_STEP_FAILURES_LIFETIME
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import (
    ENV_STEP_TIMER,
    NUM_AGENT_STEPS_SAMPLED,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    NUM_EPISODES,
    NUM_EPISODES_LIFETIME,
    NUM_MODULE_STEPS_SAMPLED,
    NUM_MODULE_STEPS_SAMPLED_LIFETIME,
    RLMODULE_INFERENCE_TIMER,
)

from rllib_damarl.algorithms.dama_ddpg.joint_replay_buffer import COLUMNS, JointSamples
from rllib_damarl.delays.pending_actions import PendingActions
from rllib_damarl.integration import env_state
from rllib_damarl.integration.batched_envs import BatchedDelayedMPE, batched_unsupported
from rllib_damarl.integration.with_delays import DelayAwareConnectorFactory, policy_id_of

logger = logging.getLogger(__name__)

_EVERY_AGENT = "DAMA-DDPG's joint transitions need every agent to act at every env step of an episode"

STANDARD_PATH_HINT = (
    "use the standard sampling path: config.env_runners(env_runner_cls="
    "ray.rllib.env.multi_agent_env_runner.MultiAgentEnvRunner)"
)


class EpisodeSummary:
    """What :class:`JointEnvRunner`'s episode callbacks receive in place of a ``MultiAgentEpisode``:
    the episode so far (``len()``, ``get_return()``, ``agent_returns``, the done flags)."""

    __slots__ = ("id_", "env_index", "length", "agent_returns", "is_terminated", "is_truncated", "_start")

    def __init__(self, env_index: int, agents: list):
        self.id_ = uuid.uuid4().hex
        self.env_index = env_index
        self.length = 0
        self.agent_returns = {aid: 0.0 for aid in agents}
        self.is_terminated = self.is_truncated = False
        self._start = time.perf_counter()

    def __len__(self) -> int:
        return self.length

    @property
    def env_t(self) -> int:
        return self.length

    @property
    def is_done(self) -> bool:
        return self.is_terminated or self.is_truncated

    def get_return(self) -> float:
        return float(sum(self.agent_returns.values()))

    def get_duration_s(self) -> float:
        return time.perf_counter() - self._start

    def __getstate__(self) -> dict:  # the start time is a process's clock: saved as time elapsed
        state = {k: getattr(self, k) for k in self.__slots__ if k != "_start"}
        return {**state, "elapsed_s": self.get_duration_s()}

    def __setstate__(self, state: dict) -> None:
        for k in self.__slots__:
            if k != "_start":
                setattr(self, k, state[k])
        self._start = time.perf_counter() - state["elapsed_s"]


class _Policy:
    """One policy's slice of the game: its agents and how its actions reach the env."""

    __slots__ = ("pid", "agents", "low", "high")

    def __init__(self, pid: str, agents: list, space: Any, clip: bool):
        self.pid, self.agents = pid, agents
        bounded = clip and hasattr(space, "low") and np.issubdtype(space.dtype, np.floating)
        self.low, self.high = (space.low, space.high) if bounded else (None, None)


class JointEnvRunner(MultiAgentEnvRunner):
    """See the module docstring. Built by RLlib from ``config.env_runner_cls`` (DAMA-DDPG's default)."""

    def __init__(self, config, **kwargs):
        super().__init__(config=config, **kwargs)
        if self.env is None:  # the local runner when sampling is remote: it never samples
            return
        e2m, m2e = self.config._env_to_module_connector, self.config._module_to_env_connector
        if e2m is not None and not (isinstance(e2m, DelayAwareConnectorFactory) and e2m.previous is None):
            raise ValueError(
                f"JointEnvRunner runs no env-to-module connector pieces besides PendingActions "
                f"(got {e2m!r}); {STANDARD_PATH_HINT}"
            )
        if m2e is not None:
            raise ValueError(
                f"JointEnvRunner runs no module-to-env connector pieces (got {m2e!r}); {STANDARD_PATH_HINT}"
            )
        self._pending_actions = next((c for c in self._env_to_module.connectors if isinstance(c, PendingActions)), None)
        possible = sorted(self.env.envs[0].unwrapped.possible_agents, key=str)
        self._agents = possible
        policy_of = {aid: policy_id_of(self.config, aid) for aid in possible}
        self._policies = [
            _Policy(
                pid,
                [a for a in possible if policy_of[a] == pid],
                self.env.envs[0].unwrapped.get_action_space(next(a for a in possible if policy_of[a] == pid)),
                self.config.clip_actions,
            )
            for pid in sorted(set(policy_of.values()), key=str)
        ]
        self._step_callbacks = bool(self.config.callbacks_on_episode_step) or any(
            type(cb).on_episode_step is not RLlibCallback.on_episode_step for cb in self._callbacks
        )
        self._obs: list[dict | None] = []  # per sub-env: agent -> current (augmented) observation
        self._summaries: list[EpisodeSummary | None] = []
        self._autoreset = np.zeros(0, bool)
        # The batched step (all sub-envs in one call), where it supports them: built at the first
        # sample, dropped when the envs are replaced. While it steps, ``_x`` (policy -> (envs, agents
        # of the policy, width)) holds the current observations and ``_obs`` lags behind.
        self._batched: BatchedDelayedMPE | None = None
        self.batched_unsupported: str | None = "not decided yet (it is, at the first sample)"
        self._x: dict[str, np.ndarray] = {}
        self._obs_stale = False

    @override(MultiAgentEnvRunner)
    def make_module(self):
        """RLlib's modules, switched to eval mode once: ``_act`` calls their ``_forward_*`` methods
        directly, where ``TorchRLModule.forward_*`` would switch to eval and back on every call (the
        actor has no layer that behaves differently in training mode)."""
        super().make_module()
        if self.module is not None:
            self.module.foreach_module(lambda mid, m: m.eval(), return_dict=False)

    @override(MultiAgentEnvRunner)
    def apply(self, func, *args, **kwargs):
        """RLlib's remote entry point. Without ``restart_failed_env_runners`` an error is raised to
        the driver, with its message (RLlib's own ``apply`` ends the process, and the driver then
        sees only an ``ActorDiedError``); with it, RLlib's behavior: the process ends and is restarted."""
        if self.config.restart_failed_env_runners:
            return super().apply(func, *args, **kwargs)
        return func(self, *args, **kwargs)

    # -- sampling state (checkpoints that continue bit for bit) ---------------------------------
    def get_sampling_state(self) -> bytes | None:
        """The sub-envs as they stand (the world mid-episode, the delay queues, every random
        generator they hold) and this loop's view of them (current observations, episode summaries,
        which sub-envs reset on the next vector step), pickled by :func:`rllib_damarl.integration.env_state.dumps`;
        None for a runner without envs.

        Raises:
            ValueError: if a sub-env cannot be pickled (it names the env; turn
                ``store_envs_in_checkpoints`` off for it).
        """
        if self.env is None:
            return None
        self._leave_batch()  # the sub-envs and their observations as they stand
        try:
            return env_state.dumps(
                {
                    "envs": list(self.env.envs),
                    "obs": self._obs,
                    "summaries": self._summaries,
                    "autoreset": self._autoreset,
                    "needs_initial_reset": self._needs_initial_reset,
                }
            )
        except Exception as e:  # noqa: BLE001 - pickle raises many types
            raise env_state.unpicklable_env_error(self.env.envs[0], e) from e

    def set_sampling_state(self, state: bytes) -> None:
        """Replaces the sub-envs and the loop's view of them by a :meth:`get_sampling_state`'s: the
        next ``sample()`` continues their episodes (or resets them) as the saved runner would have."""
        saved = env_state.loads(state)
        if len(saved["envs"]) != self.num_envs:
            raise ValueError(
                f"the checkpoint holds {len(saved['envs'])} sub-envs, this env runner has "
                f"{self.num_envs} (num_envs_per_env_runner must match to restore the envs)"
            )
        for i, env in enumerate(saved["envs"]):
            self.env.envs[i].close()
            self.env.envs[i] = env
        self._obs, self._summaries = saved["obs"], saved["summaries"]
        self._autoreset, self._needs_initial_reset = saved["autoreset"], saved["needs_initial_reset"]
        self._drop_batch()

    # -- envs -------------------------------------------------------------------------------------
    def _observe(self, obs: dict, infos: dict, at_reset: bool) -> dict:
        """agent -> the observation its policy sees (float32, flat; augmented by PendingActions)."""
        if set(obs) != set(self._agents):
            missing = sorted(map(str, set(self._agents) - set(obs)))
            raise ValueError(f"agents {missing} got no observation at this env step; {_EVERY_AGENT}")
        pa = self._pending_actions
        if pa is None:
            return {aid: np.asarray(o, np.float32).reshape(-1) for aid, o in obs.items()}
        return {
            aid: np.asarray(pa.augment_from_info(aid, o, infos.get(aid, {}), at_reset), np.float32).reshape(-1)
            for aid, o in obs.items()
        }

    def _begin_episode(self, i: int, obs: dict, infos: dict) -> None:
        self._obs[i] = self._observe(obs, infos, at_reset=True)
        self._summaries[i] = EpisodeSummary(i, self._agents)
        self._autoreset[i] = False
        self._episode_callback("on_episode_start", i)
        if self._batched is not None:
            self._enter_batch(i)

    # -- the batched step ---------------------------------------------------------------------------
    @override(MultiAgentEnvRunner)
    def make_env(self) -> None:
        super().make_env()
        self._drop_batch()

    def _drop_batch(self) -> None:
        """The sub-envs were replaced: the batched step is decided again at the next sample."""
        self._batched, self._x, self._obs_stale = None, {}, False
        self.batched_unsupported = "not decided yet (it is, at the first sample)"

    def _decide_batch(self) -> None:
        """Builds the batched step if it supports the sub-envs (``batched_unsupported`` says why not)."""
        if self._batched is not None or self.env is None:
            return
        why = None if self.config.batched_env_step else "training(batched_env_step=False)"
        if why is None and self._step_callbacks:
            why = "on_episode_step callbacks (they see each sub-env after each of its steps)"
        augmentations = self._pending_actions._augmentations if self._pending_actions is not None else {}
        why = why or batched_unsupported(self.env.envs, augmentations)
        self.batched_unsupported = why
        if why is None:
            self._batched = BatchedDelayedMPE(self.env.envs, augmentations)
            self._x = {
                p.pid: np.zeros((self.num_envs, len(p.agents), self._width(p)), np.float32) for p in self._policies
            }
            for i in range(self.num_envs):
                if self._obs[i] is not None and not self._autoreset[i]:
                    self._enter_batch(i)

    def _width(self, p: _Policy) -> int:
        return int(self.module[p.pid].observation_space.shape[0])

    def _enter_batch(self, i: int) -> None:
        """Sub-env i (just reset, or stepped on its own) into the batch, with its observations."""
        self._batched.load(i)
        for p in self._policies:
            self._x[p.pid][i] = np.stack([self._obs[i][a] for a in p.agents])

    def _leave_batch(self) -> None:
        """Every sub-env and its observations up to date, from the batch (before a sub-env steps on
        its own, or is saved)."""
        if self._batched is None or not self._obs_stale:
            return
        for i in range(self.num_envs):
            if self._obs[i] is None or self._autoreset[i]:
                continue
            self._batched.write_back(i)
            self._obs[i] = {a: self._x[p.pid][i, j] for p in self._policies for j, a in enumerate(p.agents)}
        self._obs_stale = False

    def _reset_all(self) -> None:
        """Resets every sub-env (seeded with seed + i on the first reset, as RLlib's vector env does)."""
        seed = self._seed if self._needs_initial_reset else None
        n = self.num_envs
        self._obs, self._summaries, self._autoreset = [None] * n, [None] * n, np.zeros(n, bool)
        for i, env in enumerate(self.env.envs):
            obs, infos = env.reset(seed=None if seed is None else seed + i)
            self._begin_episode(i, obs, infos)
        self._needs_initial_reset = False

    def _episode_callback(self, which: str, i: int) -> None:
        make_callback(
            which,
            callbacks_objects=self._callbacks,
            callbacks_functions=getattr(self.config, f"callbacks_{which}"),
            kwargs=dict(
                episode=self._summaries[i],
                env_runner=self,
                metrics_logger=self.metrics,
                env=self.env.unwrapped,
                rl_module=self.module,
                env_index=i,
            ),
        )

    # -- actions ----------------------------------------------------------------------------------
    def _act(
        self, acting: list[int], obs: dict[str, np.ndarray], explore: bool, random_actions: bool, t: int
    ) -> dict[str, np.ndarray]:
        """policy -> chosen actions (len(acting), agents of the policy, ...), in env units: one
        forward per policy over ``obs[policy]`` (len(acting), agents of the policy, obs width)."""
        out = {}
        if random_actions:
            sub = [self.env.envs[i].unwrapped for i in acting]
            for p in self._policies:
                out[p.pid] = np.asarray([[e.get_action_space(a).sample() for a in p.agents] for e in sub])
            return out
        with self.metrics.log_time(RLMODULE_INFERENCE_TIMER):  # all modules' forwards, as RLlib times them
            for p in self._policies:
                batch = {Columns.OBS: torch.from_numpy(obs[p.pid].reshape(-1, obs[p.pid].shape[-1]))}
                module = self.module[p.pid]
                fwd = module._forward_exploration(batch, t=t) if explore else module._forward_inference(batch)
                actions = fwd[Columns.ACTIONS].numpy()
                out[p.pid] = actions.reshape((len(acting), len(p.agents)) + actions.shape[1:])
        return out

    # -- the sampling loop ------------------------------------------------------------------------
    @override(MultiAgentEnvRunner)
    def _sample(self, *, num_timesteps=None, num_episodes=None, explore, random_actions=False, force_reset=False):
        if force_reset or num_episodes is not None or self._needs_initial_reset:
            self._reset_all()
        if num_episodes is not None:
            self._needs_initial_reset = True
        self._decide_batch()
        steps: list[_Step] = []
        finished: list[str] = []  # episode ids, in the order they ended
        env_ts = eps = 0
        n_runners = self.config.num_env_runners or 1
        while (eps < num_episodes) if num_timesteps is None else (env_ts < num_timesteps):
            acting = [i for i in range(self.num_envs) if not self._autoreset[i]]
            step = None
            if acting:
                if self._batched is not None and len(acting) == self.num_envs:
                    obs = {p.pid: self._x[p.pid].copy() for p in self._policies}
                else:
                    self._leave_batch()
                    obs = {
                        p.pid: np.stack([np.stack([self._obs[i][a] for a in p.agents]) for i in acting])
                        for p in self._policies
                    }
                t = (self.num_env_steps_sampled_lifetime // n_runners + env_ts) * n_runners
                step = _Step(
                    acting,
                    obs,
                    self._act(acting, obs, explore, random_actions, t),
                    [self._summaries[i].id_ for i in acting],
                )
            try:
                ended = self._step_envs(step)
            except _EnvStepFailure:  # envs recreated: keep the episodes that had ended, start afresh
                env_ts = 0
                kept = set(finished)
                steps = [s.only(kept) for s in steps if kept.intersection(s.episode_ids)]
                self._reset_all()
                continue
            if step is not None:
                steps.append(step)
                env_ts += len(acting)
            if ended:  # counted as RLlib counts them: all that ended, even past a num_episodes goal
                self.metrics.log_value(NUM_EPISODES, len(ended), reduce="sum")
                self.metrics.log_value(NUM_EPISODES_LIFETIME, len(ended), reduce="lifetime_sum")
            for i in ended:  # RLlib's order; with num_episodes it stops returning (and ending) at the goal
                if num_episodes is not None and eps >= num_episodes:
                    break
                finished.append(self._summaries[i].id_)
                self._end_episode(i)
                eps += 1
        if num_episodes is not None:  # whole episodes only, as RLlib returns them
            kept = set(finished)
            steps = [s.only(kept) for s in steps if kept.intersection(s.episode_ids)]
        return [self._joint_samples(steps, finished)]

    def _step_envs(self, step: _Step | None) -> list[int]:
        """Steps every acting sub-env (the others reset) and fills the step's record; returns the
        sub-envs whose episode ended. All of them at once where the batched step can (every sub-env
        acting), else one by one."""
        if step is not None and self._batched is not None and len(step.acting) == self.num_envs:
            return self._step_batched(step)
        self._leave_batch()
        ended, env_step_s = [], 0.0
        sent = (
            {}
            if step is None
            else {  # what the env gets: the chosen actions, clipped into the bounds
                p.pid: step.actions[p.pid] if p.low is None else np.clip(step.actions[p.pid], p.low, p.high)
                for p in self._policies
            }
        )
        for i, env in enumerate(self.env.envs):
            if self._autoreset[i]:
                obs, infos = self._try(env.reset)
                self._begin_episode(i, obs, infos)
                continue
            k = step.acting.index(i)
            action_dict = {a: sent[p.pid][k, j] for p in self._policies for j, a in enumerate(p.agents)}
            start = time.perf_counter()
            obs, rewards, terms, truncs, infos = self._try(lambda: env.step(action_dict))  # noqa: B023 (called at once)
            env_step_s += time.perf_counter() - start
            summary = self._summaries[i]
            summary.length += 1
            term_all, trunc_all = bool(terms.get("__all__", False)), bool(truncs.get("__all__", False))
            if not (term_all or trunc_all) and any(terms.get(a) or truncs.get(a) for a in self._agents):
                early = sorted(str(a) for a in self._agents if terms.get(a) or truncs.get(a))
                raise ValueError(f"agents {early} ended before the episode did; {_EVERY_AGENT}")
            x_next = self._observe(obs, infos, at_reset=False)
            for p in self._policies:
                for j, a in enumerate(p.agents):
                    r = rewards.get(a, 0.0) or 0.0
                    step.rewards[p.pid][k, j] = r
                    step.next_obs[p.pid][k, j] = x_next[a]
                    step.terminateds[p.pid][k, j] = bool(terms.get(a, False)) or term_all
                    summary.agent_returns[a] += float(r)
            self._obs[i] = x_next
            if self._batched is not None:
                self._enter_batch(i)
            if self._step_callbacks:
                self._episode_callback("on_episode_step", i)
            if term_all or trunc_all:
                summary.is_terminated, summary.is_truncated = term_all, trunc_all
                self._autoreset[i] = True
                ended.append(i)
        if step is not None:  # one value per vector step, as RLlib times its vector env's step
            self.metrics.log_value(ENV_STEP_TIMER, env_step_s, reduce="ema")
        return ended

    def _step_batched(self, step: _Step) -> list[int]:
        """:meth:`_step_envs` for every sub-env at once (:class:`BatchedDelayedMPE`): the same record,
        summaries and ended episodes."""
        chosen = {}
        for p in self._policies:
            sent = step.actions[p.pid] if p.low is None else np.clip(step.actions[p.pid], p.low, p.high)
            chosen.update({a: sent[:, j] for j, a in enumerate(p.agents)})
        start = time.perf_counter()
        x, rewards, truncated = self._try(lambda: self._batched.step(chosen))
        self.metrics.log_value(ENV_STEP_TIMER, time.perf_counter() - start, reduce="ema")
        for p in self._policies:
            step.rewards[p.pid][:] = np.stack([rewards[a] for a in p.agents], axis=1)
            step.next_obs[p.pid][:] = np.stack([x[a] for a in p.agents], axis=1)
            self._x[p.pid] = step.next_obs[p.pid].copy()  # a reset writes its rows: not into the record
        self._obs_stale = True
        returns = {a: rewards[a].tolist() for a in self._agents}
        for i, summary in enumerate(self._summaries):
            summary.length += 1
            for a in self._agents:
                summary.agent_returns[a] += returns[a][i]
        ended = [int(i) for i in np.flatnonzero(truncated)]
        for i in ended:  # MPE episodes end by truncation only
            self._batched.write_back(i, ended=True)
            self._summaries[i].is_terminated, self._summaries[i].is_truncated = False, True
            self._autoreset[i] = True
        return ended

    def _try(self, call):
        """Runs an env call; on failure restarts the envs if ``restart_failed_sub_environments``
        (the caller then drops the unfinished episodes and resets), else re-raises like RLlib."""
        try:
            return call()
        except Exception as e:  # noqa: BLE001 - RLlib's contract: recreate the env or raise
            self.metrics.log_value(NUM_ENV_STEP_FAILURES_LIFETIME, 1, reduce="lifetime_sum")
            if not self.config.restart_failed_sub_environments:
                logger.exception("JointEnvRunner: an env step failed and restart_failed_sub_environments is False")
                raise RuntimeError(
                    f"the env failed: {type(e).__name__}: {e} (fault_tolerance("
                    "restart_failed_sub_environments=True) recreates failed envs)"
                ) from e
            logger.exception(f"JointEnvRunner: an env step failed; recreating the envs. The error: {e}")
            self.make_env()
            raise _EnvStepFailure from e

    def _end_episode(self, i: int) -> None:
        s = self._summaries[i]
        modules: dict[str, float] = {}
        for p in self._policies:
            modules[p.pid] = sum(s.agent_returns[a] for a in p.agents)
        self._episode_callback("on_episode_end", i)
        self._log_episode_metrics(
            s.length,
            s.get_return(),
            s.get_duration_s(),
            {str(a): r for a, r in s.agent_returns.items()},
            modules,
            {str(a): s.length for a in self._agents},
        )

    def _joint_samples(self, steps: list[_Step], finished: list[str]) -> JointSamples:
        """The recorded steps as joint rows, in the standard path's buffer order (episodes that
        ended, in the order they ended, then the ongoing ones by sub-env)."""
        rank = {eid: r for r, eid in enumerate(finished)}
        keys = [rank.get(eid, len(finished) + i) for s in steps for i, eid in zip(s.acting, s.episode_ids)]
        n = len(keys)
        if n == 0:
            return JointSamples({}, 0, 0)
        order = np.argsort(np.asarray(keys), kind="stable")
        out = {
            p.pid: {col: np.concatenate([s.column(col)[p.pid] for s in steps])[order] for col in COLUMNS}
            for p in self._policies
        }
        self._log_steps(n)
        return JointSamples(out, n, n * len(self._agents))

    def _log_steps(self, n: int) -> None:
        self.metrics.log_value(NUM_ENV_STEPS_SAMPLED, n, reduce="sum")
        self.metrics.log_value(NUM_ENV_STEPS_SAMPLED_LIFETIME, n, reduce="lifetime_sum", with_throughput=True)
        for p in self._policies:
            for a in p.agents:
                self.metrics.log_value((NUM_AGENT_STEPS_SAMPLED, str(a)), n, reduce="sum")
                self.metrics.log_value((NUM_AGENT_STEPS_SAMPLED_LIFETIME, str(a)), n, reduce="lifetime_sum")
            self.metrics.log_value((NUM_MODULE_STEPS_SAMPLED, p.pid), n * len(p.agents), reduce="sum")
            self.metrics.log_value((NUM_MODULE_STEPS_SAMPLED_LIFETIME, p.pid), n * len(p.agents), reduce="lifetime_sum")
        self._log_env_steps(metric=self._metrics_num_env_steps_sampled, num_steps=n)


class _EnvStepFailure(Exception):
    """An env call failed and the envs were recreated (``restart_failed_sub_environments``)."""


class _Step:
    """One vector step's joint rows, one per acting sub-env: per policy ``(rows, agents, ...)``."""

    __slots__ = ("acting", "obs", "actions", "rewards", "next_obs", "terminateds", "episode_ids")

    def __init__(self, acting: list[int], obs: dict, actions: dict, episode_ids: list[str]):
        self.acting, self.obs, self.actions, self.episode_ids = acting, obs, actions, episode_ids
        self.rewards = {pid: np.zeros(o.shape[:2], np.float32) for pid, o in obs.items()}
        self.next_obs = {pid: np.empty_like(o) for pid, o in obs.items()}
        self.terminateds = {pid: np.zeros(o.shape[:2], bool) for pid, o in obs.items()}

    def column(self, col: str) -> dict:
        return {
            Columns.OBS: self.obs,
            Columns.ACTIONS: self.actions,
            Columns.REWARDS: self.rewards,
            Columns.NEXT_OBS: self.next_obs,
            Columns.TERMINATEDS: self.terminateds,
        }[col]

    def only(self, episode_ids: set) -> _Step:
        """The rows of the given episodes only."""
        keep = np.asarray([e in episode_ids for e in self.episode_ids])
        out = _Step(
            [i for i, k in zip(self.acting, keep) if k],
            {p: v[keep] for p, v in self.obs.items()},
            {p: v[keep] for p, v in self.actions.items()},
            [e for e in self.episode_ids if e in episode_ids],
        )
        out.rewards = {p: v[keep] for p, v in self.rewards.items()}
        out.next_obs = {p: v[keep] for p, v in self.next_obs.items()}
        out.terminateds = {p: v[keep] for p, v in self.terminateds.items()}
        return out
