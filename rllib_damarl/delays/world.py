"""The delayed world: a MultiAgentEnv wrapper that owns per-agent action and observation delays.

What executes when (agent i, action delay ``k`` steps, observation delay ``d`` steps):

* Reset: i's queue holds ``k`` copies of its initial action (default: the no-op, zeros clipped into
  Box bounds or 0 for Discrete). The observation is the wrapped env's reset observation.
* Step t with chosen action ``u_t``: the env executes the oldest queued action (``u_{t-k}``, or the
  initial action while ``t < k``) and ``u_t`` joins the queue. For a fractional delay
  ``k = I + f`` on a Box action the executed action is ``f * u_{t-I-1} + (1-f) * u_{t-I}``.
  Rewards, terminations, truncations and infos of that executed step pass through.
* Observation delay ``d``: at step t the agent receives the observation, reward and info produced
  ``d`` steps earlier. Start padding: until ``d`` steps have passed it receives its first (reset)
  observation again with reward 0. Episode end (flush): when the wrapped env ends for the agent, the
  agent keeps receiving its ``d`` outstanding observations and rewards, one per step, with its actions
  ignored, and gets its termination / truncation flag with the last of them. So the delivered
  rewards always sum to the true return, and no delayed observation is lost. End alignment: when
  the wrapped env ends (``__all__``), every agent still in the episode gets its flag in the same
  step, the one in which the last of them receives its last output; an agent through its outputs
  before then receives its final observation again, reward 0, actions ignored (end padding, the
  mirror of the start padding). So with different observation delays the agents' episodes still
  end together, as a joint transition needs; with equal ones nothing changes.
* Audits: ``infos[agent]["executed_action"]`` is the action executed for the agent in this step;
  ``infos[agent]["action_delay"]`` the delay of the action chosen in this step (its steps);
  ``infos[agent]["pending_actions"]`` is the tuple of the agent's last ``ceil(k) + d`` chosen actions,
  oldest first (the initial action where none was chosen yet), exactly as the env executes them. It
  is what :class:`~rllib_damarl.PendingActions` appends to the observation.
  ``infos[agent]["pending_delays"]`` is, slot by slot, the delay each of those actions was sent with
  (its steps; 0 for the initial actions, which are at the actuator from the start): what
  ``observe_delay`` appends.
* Agents that finish early drop out (their queues are discarded with them); agents that appear
  later start with a fresh queue. Delays count each agent's own steps.
* With every delay 0 the wrapper is the identity (same observations, rewards, flags; infos gain the
  four audit keys).
* Random delays (:class:`~rllib_damarl.RandomDelay`, per episode or per step, conservative,
  shared) and their executed-action rule: see :mod:`rllib_damarl.delays.models`. Each agent's draws
  come from its own stream seeded by ``reset(seed=...)``; observation delays are constant.

Actions are copied on arrival; stored copies are read-only and the wrapped env gets a fresh copy.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.rllib.utils.annotations import override
from typing_extensions import Unpack

from rllib_damarl.delays.config import (
    AgentDelay,
    AgentID,
    DelayConfig,
    DelayKeywords,
    PolicyID,
    check_episode_length,
    resolve_spec,
)
from rllib_damarl.delays.keys import ACTION_DELAY, EXECUTED_ACTION, PENDING_ACTIONS, PENDING_DELAYS
from rllib_damarl.delays.spaces import seed_action_spaces


def _frozen_copy(action: Any) -> Any:
    """An immutable copy of an action as it arrived (arrays become read-only copies)."""
    if type(action) is np.ndarray:
        arr = action.copy()
    elif isinstance(action, (np.ndarray, list, tuple)):
        arr = np.array(action, copy=True)
    else:
        return action
    arr.flags.writeable = False
    return arr


_NOT_EXECUTED = object()  # no action of the agent ran in this step (it is flushing its outputs)


def _fresh(action: Any) -> Any:
    return action.copy() if type(action) is np.ndarray else action


class _Delivery:
    """One world step's output for one agent, waiting out the observation delay."""

    __slots__ = ("obs", "reward", "terminated", "truncated", "info", "due")

    def __init__(self, obs, reward, terminated, truncated, info, due):
        self.obs, self.reward, self.info, self.due = obs, reward, info, due
        self.terminated, self.truncated = terminated, truncated


class _Draws:
    """The delays a random model draws for one agent, or for every agent sharing the model
    (``shared=True``): one per episode, or one per step index (the same for all who share it)."""

    __slots__ = ("model", "rng", "episode", "by_step")

    def __init__(self, model, rng: np.random.Generator):
        self.model, self.rng, self.episode, self.by_step = model, rng, None, {}

    def new_episode(self) -> None:
        self.episode, self.by_step = (self.model.draw(self.rng) if self.model.per == "episode" else None), {}

    def at(self, t: int) -> int:
        if self.episode is not None:
            return self.episode
        if t not in self.by_step:
            self.by_step = {k: v for k, v in self.by_step.items() if k >= t - 1}  # keep it short
            self.by_step[t] = self.model.draw(self.rng)
        return self.by_step[t]


class _AgentChannel:
    """An agent's link to the world: its chosen-action history and its observation inbox."""

    __slots__ = (
        "whole",
        "fraction",
        "d",
        "dtype",
        "history",
        "inbox",
        "first_obs",
        "carry_reward",
        "steps",
        "received",
        "ended",
        "draws",
        "delay",
        "chosen",
        "in_flight",
        "latched",
        "sent_delays",
        "final",
    )

    def __init__(self, delay: AgentDelay, space: gym.Space, first_obs: Any, draws: _Draws | None = None):
        self.whole, self.fraction, self.d = delay.whole_steps, delay.fraction, delay.observation_steps
        self.dtype = space.dtype
        self.history: deque = deque(
            [_frozen_copy(delay.initial_action)] * delay.pending_length, maxlen=delay.pending_length
        )
        self.sent_delays: deque = deque([0] * delay.pending_length, maxlen=delay.pending_length)  # per history slot
        self.inbox: deque[_Delivery] = deque()
        self.first_obs = first_obs
        self.carry_reward = 0.0
        self.steps = 0  # wrapper steps this agent has taken
        self.received = 0  # world steps this agent has taken
        self.ended = False  # the wrapped env is done with this agent (it may still be flushing)
        self.final: _Delivery | None = None  # its last output, held while others flush (end padding)
        k = delay.action_steps  # the delay of the latest chosen action (infos["action_delay"])
        self.delay = int(k) if float(k).is_integer() else k
        self.draws = draws  # a random delay model's draws (None: constant)
        self.chosen = 0  # actions chosen so far
        self.in_flight: list = []  # per-step random delays: (chosen at, arrives at, action)
        self.latched = (-1, _frozen_copy(delay.initial_action))  # (chosen at, action) executing now
        if draws is not None and draws.model.per == "episode":
            self.whole = self.delay = draws.at(0)

    def choose(self, u: Any) -> Any:
        """Records chosen action ``u`` and returns the action to execute now."""
        if self.draws is not None and self.draws.model.per == "step":
            return self._choose_per_step(u)
        whole, f, history = self.whole, self.fraction, self.history
        newest = u if whole == 0 else history[-whole]
        if f > 0.0:
            older = history[-(whole + 1)]
            newest = (f * np.asarray(older) + (1.0 - f) * np.asarray(newest)).astype(self.dtype)
        if history.maxlen:
            history.append(u)
            self.sent_delays.append(self.delay)
        self.chosen += 1
        return newest

    def _choose_per_step(self, u: Any) -> Any:
        """Per-step random delays: ``u`` arrives ``delay`` steps from now; the executed action is the
        most recently chosen one among those that have arrived (older late arrivals are dropped)."""
        t = self.chosen
        self.delay = self.draws.at(t)
        self.in_flight.append((t, t + self.delay, u))
        arrived = [a for a in self.in_flight if a[1] <= t]
        if arrived:
            newest = max(arrived, key=lambda a: a[0])
            if newest[0] > self.latched[0]:
                self.latched = (newest[0], newest[2])
            self.in_flight = [a for a in self.in_flight if a[1] > t]
        self.history.append(u)
        self.sent_delays.append(self.delay)
        self.chosen += 1
        return self.latched[1]

    def receive(self, obs, reward, terminated, truncated, info) -> None:
        """Queues the world's output of the agent's next step, due ``d`` steps later."""
        self.received += 1
        self.inbox.append(
            _Delivery(obs, reward + self.carry_reward, terminated, truncated, info, self.received + self.d)
        )
        self.carry_reward = 0.0

    def audited(self, info: Mapping, *, stepped: bool = True, executed: Any = _NOT_EXECUTED) -> dict:
        """``info`` with the world's audit keys for this agent: after a step the action ``executed``
        (if one ran) and the delay of the action just chosen; always its pending actions and their
        delays (see the module docstring)."""
        out = dict(info)
        if stepped:
            if executed is not _NOT_EXECUTED:
                out[EXECUTED_ACTION] = executed
            out[ACTION_DELAY] = self.delay
        out[PENDING_ACTIONS] = tuple(self.history)
        out[PENDING_DELAYS] = tuple(self.sent_delays)
        return out

    def deliver(self) -> _Delivery:
        """Takes one wrapper step and returns its output: the oldest queued output if it is due,
        else the end padding (its final output again, reward 0) once it has one, else the start
        padding (first observation, reward 0)."""
        self.steps += 1
        if self.inbox and self.inbox[0].due <= self.steps:
            return self.inbox.popleft()
        if self.final is not None:
            return _Delivery(self.final.obs, 0.0, self.final.terminated, self.final.truncated, {}, self.steps)
        return _Delivery(self.first_obs, 0.0, False, False, {}, self.steps)


class DelayedMultiAgentEnv(MultiAgentEnv):
    """Wraps any :class:`ray.rllib.env.MultiAgentEnv` with per-agent action and observation delays.

    Args:
        env: the wrapped multi-agent env.
        **delays: the delay keywords (:class:`~rllib_damarl.delays.config.DelayKeywords`):
            ``action_delay`` in steps (int, or a float for Box actions) or a delay model, for all agents
            or per agent id (or per policy id, with ``policy_of``); ``observation_delay`` in whole
            steps; ``action_delay_s`` / ``observation_delay_s`` the same in seconds (need ``dt``;
            an env with a ``dt`` attribute gives it, and a ``dt`` given must agree); ``initial_action``
            (fills each queue at reset: one action, or per agent); ``rounding`` ("ceil" | "floor" |
            "nearest") for fractional delays that cannot be blended.
        policy_of: agent id -> policy id, to key delays by policy.
        aware: which agents (or policies) see their pending actions. The world does not use it; it
            is resolved here, with the delays, into :attr:`delay_spec` (a :class:`DelaySpec`), which the
            :class:`PendingActions` built from this env takes as it is.
        observe_delay: which delay-aware agents (or policies) also see the delay each pending
            action was sent with (``infos[agent]["pending_delays"]``); resolved like ``aware``.

    Raises:
        ValueError: see :meth:`DelayConfig.resolve`.
    """

    def __init__(
        self,
        env: MultiAgentEnv,
        *,
        policy_of: Mapping[AgentID, PolicyID] | None = None,
        aware: bool | Mapping[Any, bool] = True,
        observe_delay: bool | Mapping[Any, bool] = False,
        **delays: Unpack[DelayKeywords],
    ):
        super().__init__()
        if not isinstance(env, MultiAgentEnv):
            raise TypeError(f"DelayedMultiAgentEnv wraps a ray.rllib.env.MultiAgentEnv, got {type(env).__name__}")
        self.env = env
        self.possible_agents = list(env.possible_agents or env.agents)
        self.observation_spaces = {a: env.get_observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: env.get_action_space(a) for a in self.possible_agents}
        self.delay_config = DelayConfig.from_dict(delays).with_dt(getattr(env, "dt", None))
        self.policy_of = dict(policy_of) if policy_of else None
        self.delays: dict[AgentID, AgentDelay] = self.delay_config.resolve(
            self.possible_agents, self.action_spaces, self.policy_of
        )
        check_episode_length(self.delays, getattr(env, "max_episode_steps", None))
        # (not ``spec``: gymnasium's make() sets that to its EnvSpec)
        self.delay_spec = resolve_spec(self.delays, aware, observe_delay, self.possible_agents, self.policy_of)
        self.agents = []
        self._channels: dict[AgentID, _AgentChannel] = {}
        self._env_done = False
        self._all_flags = (False, False)
        self._draws: dict[AgentID, _Draws] = {}
        self._seed_draws(None)

    @property
    def dt(self) -> float | None:
        return self.delay_config.dt

    def _seed_draws(self, seed: int | None) -> None:
        """One random stream per agent with a random delay model, or per shared model; seeded from
        the reset seed (and the agent's index), so that draws do not depend on the order agents act."""
        shared: dict = {}
        for i, aid in enumerate(self.possible_agents):
            model = self.delays[aid].model
            if not self.delays[aid].random:
                continue
            if model.shared:
                if model not in shared:
                    key = [int(seed), 0x5EED, len(shared)] if seed is not None else None
                    shared[model] = _Draws(model, np.random.default_rng(key))
                self._draws[aid] = shared[model]
            else:
                self._draws[aid] = _Draws(model, np.random.default_rng(None if seed is None else [int(seed), i]))

    def _open_channel(self, aid: AgentID, first_obs: Any) -> _AgentChannel:
        if aid not in self.delays:
            raise ValueError(f"the wrapped env produced agent {aid!r}, which is not in possible_agents")
        ch = _AgentChannel(self.delays[aid], self.action_spaces[aid], first_obs, self._draws.get(aid))
        self._channels[aid] = ch
        return ch

    @override(MultiAgentEnv)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Resets the wrapped env and every queue. A seed also seeds the agents' action spaces, so
        random (warm-up) actions are reproducible."""
        if seed is not None:
            seed_action_spaces(self.action_spaces, self.possible_agents, seed)
            self._seed_draws(seed)
        for draws in set(self._draws.values()):
            draws.new_episode()
        obs, infos = self.env.reset(seed=seed, options=options)
        self._channels = {}
        self._env_done = False
        self._all_flags = (False, False)
        out_infos = {k: v for k, v in infos.items() if k not in obs}
        for aid, o in obs.items():
            ch = self._open_channel(aid, o)
            out_infos[aid] = ch.audited(infos.get(aid, {}), stepped=False)
        self.agents = list(self._channels)
        return dict(obs), out_infos

    @override(MultiAgentEnv)
    def step(self, action_dict: Mapping[AgentID, Any]):
        channels = self._channels
        executed: dict[AgentID, Any] = {}
        for aid, u in action_dict.items():
            ch = channels.get(aid)
            if ch is None:
                raise ValueError(f"got an action for agent {aid!r}, which has no observation in this episode")
            a = ch.choose(_frozen_copy(u))
            if not ch.ended:
                executed[aid] = a

        out_obs, out_rew, out_term, out_trunc, out_info = {}, {}, {}, {}, {}
        stepped: list = []  # agents whose output goes through the observation-delay inbox
        closing: list = []  # agents whose final output (with its done flag) is in this step's output
        n_open, n_seen = len(channels), 0
        if not self._env_done:
            obs, rew, term, trunc, infos = self.env.step({aid: _fresh(a) for aid, a in executed.items()})
            all_term, all_trunc = bool(term.get("__all__", False)), bool(trunc.get("__all__", False))
            if "__common__" in infos:
                out_info["__common__"] = infos["__common__"]
            for aid, o in obs.items():
                ch = channels.get(aid)
                if ch is None:  # an agent that appears later: a fresh queue, its first obs now
                    ch = self._open_channel(aid, o)
                    out_obs[aid], out_rew[aid] = o, rew.get(aid, 0.0)
                    out_info[aid] = ch.audited(infos.get(aid, {}), stepped=False)
                    continue
                n_seen += 1
                te, tr = bool(term.get(aid, False)), bool(trunc.get(aid, False))
                if (all_term or all_trunc) and not (te or tr):
                    te, tr = all_term, all_trunc and not all_term
                if ch.d == 0:  # no observation delay: the output passes straight through
                    out_obs[aid], out_rew[aid] = o, rew.get(aid, 0.0)
                    out_info[aid] = ch.audited(infos.get(aid) or {}, executed=executed.get(aid, _NOT_EXECUTED))
                    out_term[aid], out_trunc[aid] = te, tr
                    if te or tr:
                        ch.ended = True
                        closing.append(aid)
                    continue
                ch.receive(o, rew.get(aid, 0.0), te, tr, infos.get(aid) or {})
                ch.ended = te or tr
                stepped.append(aid)
            if len(obs) != len(rew) or n_seen != n_open:
                self._settle_agents_without_obs(
                    obs, rew, term, trunc, all_term, all_trunc, out_rew, out_term, out_trunc, stepped
                )
            if all_term or all_trunc:
                self._env_done = True
                self._all_flags = (all_term, all_trunc)
        if self._env_done or n_seen != n_open:  # agents flushing their observation delay deliver too
            stepped.extend(
                aid for aid, ch in channels.items() if ch.ended and aid not in stepped and aid not in closing
            )

        for aid in stepped:
            ch = channels[aid]
            due = ch.deliver()
            out_obs[aid], out_rew[aid] = due.obs, due.reward
            out_info[aid] = ch.audited(due.info, executed=executed.get(aid, _NOT_EXECUTED))
            if ch.ended and not ch.inbox:
                out_term[aid], out_trunc[aid] = due.terminated, due.truncated
                closing.append(aid)
            else:
                out_term[aid] = out_trunc[aid] = False

        # End alignment: once the env has ended, agents through their outputs wait (end padding)
        # with their done flags until the last agent still flushing its observation delay is through.
        flushing = self._env_done and any(ch.inbox for ch in channels.values())
        for aid in closing:
            if flushing:
                ch = channels[aid]
                ch.final = _Delivery(out_obs[aid], 0.0, out_term[aid], out_trunc[aid], {}, ch.steps)
                out_term[aid] = out_trunc[aid] = False
            else:
                del channels[aid]

        finished = self._env_done and not channels
        out_term["__all__"] = finished and self._all_flags[0]
        out_trunc["__all__"] = finished and self._all_flags[1]
        self.agents = list(channels)
        return out_obs, out_rew, out_term, out_trunc, out_info

    def _settle_agents_without_obs(
        self, obs, rew, term, trunc, all_term, all_trunc, out_rew, out_term, out_trunc, stepped
    ):
        """Rewards and done flags for agents that got no observation this step (turn-based envs,
        or an agent ended without a final observation)."""
        for aid, r in rew.items():
            ch = self._channels.get(aid)
            if aid in obs or ch is None:
                continue
            if ch.d == 0 and not ch.ended:
                out_rew[aid] = r
            else:
                ch.carry_reward += r
        for aid, ch in list(self._channels.items()):
            if aid in obs or ch.ended:
                continue
            te, tr = bool(term.get(aid, False)), bool(trunc.get(aid, False))
            if (all_term or all_trunc) and not (te or tr):
                te, tr = all_term, all_trunc and not all_term
            if not (te or tr):
                continue
            if ch.d == 0:  # done without a final observation: the flags alone
                out_term[aid], out_trunc[aid] = te, tr
                del self._channels[aid]
            else:  # its newest observation again, with the flags, due with the last real output
                last = ch.inbox[-1].obs if ch.inbox else ch.first_obs
                ch.inbox.append(_Delivery(last, ch.carry_reward, te, tr, {}, ch.received + ch.d))
                ch.carry_reward = 0.0
                ch.ended = True
                stepped.append(aid)

    @override(MultiAgentEnv)
    def render(self):
        return self.env.render()

    @override(MultiAgentEnv)
    def close(self):
        self.env.close()


def find_env(env: Any, predicate: Callable[[Any], bool]) -> Any | None:
    """The first env in the wrapper chain of ``env`` (a vector env's first sub-env, then each
    ``.env`` inward) for which ``predicate`` holds, or None."""
    for _ in range(32):
        if env is None:
            return None
        if predicate(env):
            return env
        if hasattr(env, "envs"):
            env = env.envs[0]
        elif hasattr(env, "env"):
            env = env.env
        else:
            return None
    return None


def find_delayed_env(env: Any) -> DelayedMultiAgentEnv:
    """The DelayedMultiAgentEnv in ``env``: itself, a vector env's first sub-env, or a wrapper's inner env."""
    found = find_env(env, lambda e: isinstance(e, DelayedMultiAgentEnv))
    if found is None:
        raise ValueError(f"no DelayedMultiAgentEnv found in {env!r}")
    return found
