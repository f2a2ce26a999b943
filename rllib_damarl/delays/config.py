"""One delay configuration, resolved per agent: the single source of truth for the delayed world
(:class:`~rllib_damarl.DelayedMultiAgentEnv`) and the delay-aware observation
(:class:`~rllib_damarl.PendingActions`).

Units. ``action_delay`` / ``observation_delay`` are in env steps (an int, or for action delays a
float such as 1.5, or a delay model: :class:`~rllib_damarl.ConstantDelay`,
:class:`~rllib_damarl.RandomDelay`, see :mod:`rllib_damarl.delays.models`); ``action_delay_s`` /
``observation_delay_s`` are in seconds and need ``dt``
(seconds per env step) to resolve to steps. A value is either one number for every agent or a
mapping whose keys are agent ids or policy ids (policy ids resolve through the agent-to-policy
mapping; agents that share a policy must then share its delay). Agents not named get delay 0.

Fractional action delays ``tau = I + f`` steps (``0 < f < 1``) follow the paper's Section II-B
remark (Schuitema et al.'s virtual effective action): for Box actions the action executed at step t
is ``f * u[t-I-1] + (1-f) * u[t-I]``. Discrete actions cannot be blended: a fractional delay is then
an error unless ``rounding`` ("ceil", "floor" or "nearest") is given. Observation delays are always
whole steps (rounded with ``rounding`` if given, an error otherwise).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal, TypedDict

import gymnasium as gym
import numpy as np

from rllib_damarl.delays.models import ConstantDelay, DelayModel, RandomDelay, parse_model

AgentID = Hashable
PolicyID = str
DelayValue = int | float | DelayModel | Mapping[Hashable, int | float | DelayModel]
Rounding = Literal["ceil", "floor", "nearest"]

ROUNDING_MODES = ("ceil", "floor", "nearest")
_WHOLE_TOL = 1e-9  # 0.4 s / 0.1 s == 4.000000000000001 is four whole steps.

SUPPORTED_ACTION_SPACES = (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete)


@dataclass(frozen=True)
class AgentDelay:
    """The resolved delays of one agent.

    ``action_steps`` may be fractional (Box actions only); ``observation_steps`` is whole.
    ``pending_length`` is the number of chosen actions that make the agent's information state
    Markov: the ``ceil(action_steps)`` actions still in flight plus the ``observation_steps``
    actions chosen since the delivered observation was generated.
    """

    action_steps: float
    observation_steps: int
    initial_action: Any
    model: DelayModel | None = None  # a RandomDelay (then action_steps is its maximum), else constant

    @property
    def whole_steps(self) -> int:
        """I in ``tau = I + f``."""
        return int(math.floor(self.action_steps + _WHOLE_TOL))

    @property
    def fraction(self) -> float:
        """f in ``tau = I + f`` (0 for whole-step delays)."""
        f = self.action_steps - self.whole_steps
        return 0.0 if f < _WHOLE_TOL else float(f)

    @property
    def queue_length(self) -> int:
        """Actions in flight: ``ceil(tau)``."""
        return self.whole_steps + (1 if self.fraction > 0 else 0)

    @property
    def pending_length(self) -> int:
        return self.queue_length + self.observation_steps

    @property
    def random(self) -> bool:
        """Whether the executed delay varies (a RandomDelay that is not conservative)."""
        return isinstance(self.model, RandomDelay) and self.model.random


@dataclass(frozen=True)
class DelaySpec:
    """The delays of a game, resolved once: per agent its :class:`AgentDelay` (delay, pending
    length, initial action) and whether it is delay-aware (sees its pending actions), checked per
    policy. The delayed world builds it from the user's keywords; the delay-aware observation
    (:class:`~rllib_damarl.PendingActions`) and DAMA-DDPG's lean sampling path take it as it is."""

    delays: Mapping[Hashable, AgentDelay]
    aware: Mapping[Hashable, bool]
    observe_delay: Mapping[Hashable, bool] = field(default_factory=dict)

    def __post_init__(self):
        for aid, observed in self.observe_delay.items():
            if observed and not self.aware.get(aid, True):
                raise ValueError(
                    f"agent {aid!r}: observe_delay=True needs a delay-aware agent (its aware is False): "
                    "the delays are read beside the pending actions"
                )

    def augmented_length(self, agent_id) -> int:
        """How many pending actions the agent's observation carries (0 if it is delay-unaware)."""
        return self.delays[agent_id].pending_length if self.aware.get(agent_id, True) else 0

    def observes_delay(self, agent_id) -> bool:
        """Whether the agent's observation also carries the delay of each pending action."""
        return bool(self.observe_delay.get(agent_id, False)) and self.augmented_length(agent_id) > 0

    def delay_scale(self, agent_id) -> float | None:
        """What the agent's observed delays are divided by (its maximum delay, at least 1); None if it
        does not observe them."""
        return max(1.0, self.delays[agent_id].action_steps) if self.observes_delay(agent_id) else None


def default_initial_action(space: gym.Space) -> Any:
    """The no-op that fills the queue at reset: zeros clipped into Box bounds, 0 for Discrete."""
    if isinstance(space, gym.spaces.Box):
        return np.clip(np.zeros(space.shape, space.dtype), space.low, space.high).astype(space.dtype)
    if isinstance(space, gym.spaces.Discrete):
        return np.int64(space.start)
    if isinstance(space, gym.spaces.MultiDiscrete):
        return np.asarray(space.start, dtype=space.dtype).copy()
    raise ValueError(f"unsupported action space {space!r}")


def _as_action(value: Any, space: gym.Space) -> Any:
    """Casts a user-given initial action into ``space``'s type (a scalar fills a whole Box)."""
    if isinstance(space, gym.spaces.Box):
        arr = np.asarray(value, dtype=space.dtype)
        if arr.ndim == 0:
            arr = np.full(space.shape, arr, dtype=space.dtype)
        return arr
    if isinstance(space, gym.spaces.Discrete):
        return np.int64(value)
    return np.asarray(value, dtype=space.dtype)


def is_search_space(value: Any) -> bool:
    """True for a Ray Tune search space (``tune.grid_search(...)`` dict or a sampler domain)."""
    if isinstance(value, Mapping) and set(value) == {"grid_search"}:
        return True
    return type(value).__module__.startswith("ray.tune.search")


def has_search_space(value: Any) -> bool:
    """True if ``value`` holds a Tune search space anywhere (nested dicts and lists)."""
    if is_search_space(value):
        return True
    if isinstance(value, Mapping):
        return any(has_search_space(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return any(has_search_space(v) for v in value)
    return False


def first_choice(value: Any) -> Any:
    """``value`` with every ``grid_search`` replaced by its first option (for probing an env)."""
    if isinstance(value, Mapping) and set(value) == {"grid_search"}:
        return first_choice(list(value["grid_search"])[0])
    if isinstance(value, Mapping):
        return {k: first_choice(v) for k, v in value.items()}
    return value


def each_choice(value: Any) -> list[tuple[str | None, Any]]:
    """``value`` once per option of each ``grid_search`` in it, the other grids at their first option
    (every value a grid holds, each seen once, without the product of the grids): a list of
    (``"path.to.key = option"``, that variant); ``[(None, first_choice(value))]`` without grids."""
    out: list[tuple[str | None, Any]] = []

    def walk(node: Any, path: tuple) -> None:
        if isinstance(node, Mapping) and set(node) == {"grid_search"}:
            for option in list(node["grid_search"]):
                where = f"{'.'.join(map(str, path))} = {option!r}"
                out.append((where, first_choice(_replaced(value, path, option))))
        elif isinstance(node, Mapping):
            for k, v in node.items():
                walk(v, path + (k,))

    walk(value, ())
    return out or [(None, first_choice(value))]


def _replaced(value: Any, path: tuple, new: Any) -> Any:
    """``value`` (nested mappings) with the item at ``path`` replaced by ``new``."""
    if not path:
        return new
    return {**value, path[0]: _replaced(value[path[0]], path[1:], new)}


@dataclass(frozen=True)
class DelayConfig:
    """A user's delay specification, before it is resolved per agent.

    Build it from the same keywords that :class:`DelayedMultiAgentEnv`, :class:`PendingActions` and
    :func:`with_delays` take; :meth:`resolve` turns it into one :class:`AgentDelay` per agent.
    """

    action_delay: DelayValue | None = None
    observation_delay: DelayValue | None = None
    action_delay_s: DelayValue | None = None
    observation_delay_s: DelayValue | None = None
    dt: float | None = None
    initial_action: Any = None
    rounding: Rounding | None = None

    def __post_init__(self) -> None:
        if self.rounding is not None and self.rounding not in ROUNDING_MODES:
            raise ValueError(f"rounding must be one of {ROUNDING_MODES} or None, got {self.rounding!r}")
        if self.dt is not None and not is_search_space(self.dt):
            if not isinstance(self.dt, (int, float)) or not math.isfinite(self.dt) or self.dt <= 0:
                raise ValueError(f"dt must be a positive number of seconds per env step, got {self.dt!r}")
        for kind in ("action", "observation"):
            if getattr(self, f"{kind}_delay") is not None and getattr(self, f"{kind}_delay_s") is not None:
                raise ValueError(f"give {kind}_delay (steps) or {kind}_delay_s (seconds), not both")

    # -- (de)serialisation: the form that travels in env_config ----------------------------------
    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in DELAY_KEYWORDS if getattr(self, k) is not None}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> DelayConfig:
        """From the delay keywords (what :class:`DelayedMultiAgentEnv`, :class:`PendingActions`,
        ``with_delays`` and a YAML's config take); an unknown keyword is an error naming the known ones."""
        unknown = set(d) - set(DELAY_KEYWORDS)
        if unknown:
            raise ValueError(f"unknown delay keys {sorted(unknown)}; the delay keywords are {list(DELAY_KEYWORDS)}")
        return cls(**d)

    def has_search_space(self) -> bool:
        """True if any field is still a Tune search space (resolve only after Tune has sampled)."""
        return has_search_space(self.to_dict())

    def with_dt(self, dt: float | None) -> DelayConfig:
        """Fills in ``dt`` from an env that declares its step length; a different explicit ``dt``
        is an error (one env, one clock)."""
        if dt is None:
            return self
        if self.dt is not None and not math.isclose(self.dt, dt, rel_tol=1e-9):
            raise ValueError(f"dt={self.dt} disagrees with the env's own step length dt={dt}")
        return DelayConfig(**{**self.to_dict(), "dt": dt})

    # -- resolution -----------------------------------------------------------------------------
    def resolve(
        self,
        agents: Sequence[AgentID],
        action_spaces: Mapping[AgentID, gym.Space],
        policy_of: Mapping[AgentID, PolicyID] | Callable[[AgentID], PolicyID] | None = None,
    ) -> dict[AgentID, AgentDelay]:
        """Resolves the delays of every agent in ``agents``.

        Args:
            agents: all agents that may appear (``possible_agents``).
            action_spaces: each agent's action space (Box, Discrete or MultiDiscrete).
            policy_of: the agent-to-policy mapping; lets mappings be keyed by policy id and checks
                that agents sharing a policy share its delays.

        Raises:
            ValueError: naming the agent and the value, for a negative or non-finite delay, a key
                that is neither an agent nor a policy, an initial action outside the action space,
                a fractional delay that cannot be blended without a rounding mode, seconds
                without ``dt``, or two agents of one policy with different delays.
        """
        if self.has_search_space():
            raise ValueError("cannot resolve delays that still hold Tune search spaces")
        agents = list(agents)
        policies = _policy_lookup(agents, policy_of)
        for aid in agents:
            space = action_spaces[aid]
            if not isinstance(space, SUPPORTED_ACTION_SPACES):
                raise ValueError(
                    f"agent {aid!r}: action space {space!r} is not supported (Box, Discrete or MultiDiscrete)"
                )
        act_steps = self._per_agent_steps("action", agents, policies)
        obs_steps = self._per_agent_steps("observation", agents, policies)
        init = _per_agent_values(
            self.initial_action,
            "initial_action",
            agents,
            policies,
            scalar_types=(int, float, np.number, np.ndarray, list, tuple),
        )

        resolved: dict[AgentID, AgentDelay] = {}
        for aid in agents:
            space = action_spaces[aid]
            k, model = act_steps[aid], None
            if isinstance(k, RandomDelay):
                model, k = k, float(k.high)
            if not _is_whole(k) and not isinstance(space, gym.spaces.Box):
                k = self._round(
                    k,
                    f"agent {aid!r}: action delay of {k:g} steps is not a whole number "
                    f"of steps and {type(space).__name__} actions cannot be blended",
                )
            d = obs_steps[aid]
            if not _is_whole(d):
                d = self._round(d, f"agent {aid!r}: observation delay of {d:g} steps is not a whole number of steps")
            if aid in init and init[aid] is not None:
                a0 = _as_action(init[aid], space)
                if not space.contains(a0):
                    raise ValueError(
                        f"agent {aid!r}: initial_action {init[aid]!r} is outside its action space {space!r}"
                    )
            else:
                a0 = default_initial_action(space)
            resolved[aid] = AgentDelay(
                action_steps=float(round(k)) if _is_whole(k) else float(k),
                observation_steps=int(round(d)),
                initial_action=a0,
                model=model,
            )
        _check_shared_policies(resolved, policies)
        return resolved

    def _per_agent_steps(self, kind: str, agents: list, policies: dict) -> dict[AgentID, float | RandomDelay]:
        steps_value = getattr(self, f"{kind}_delay")
        seconds_value = getattr(self, f"{kind}_delay_s")
        if seconds_value is not None:
            if self.dt is None:
                raise ValueError(
                    f"{kind}_delay_s={seconds_value!r} is in seconds but no dt (seconds per env step) was given"
                )
            name, raw, scale = f"{kind}_delay_s", seconds_value, 1.0 / self.dt
        else:
            name, raw, scale = f"{kind}_delay", 0 if steps_value is None else steps_value, 1.0
        raw = parse_model(raw)
        if isinstance(raw, Mapping):
            raw = {key: parse_model(v) for key, v in raw.items()}
        values = _per_agent_values(raw, name, agents, policies, scalar_types=(int, float, np.number, DelayModel))
        out = {}
        for aid in agents:
            v = values.get(aid, 0)
            if isinstance(v, ConstantDelay):
                v = v.steps
            if isinstance(v, RandomDelay):
                if kind == "observation":
                    raise ValueError(
                        f"agent {aid!r}: {name}={v!r}: observation delays are constant (a number of steps)"
                    )
                if seconds_value is not None:
                    raise ValueError(f"agent {aid!r}: {name}={v!r}: random delays are given in steps (action_delay)")
                out[aid] = v
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)):
                raise ValueError(f"agent {aid!r}: {name} must be a number, got {v!r}")
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"agent {aid!r}: {name} must be a finite number >= 0, got {v!r}")
            out[aid] = float(v) * scale
        return out

    def _round(self, steps: float, message: str) -> int:
        if self.rounding is None:
            raise ValueError(f"{message}; pass rounding='ceil', 'floor' or 'nearest'")
        if self.rounding == "ceil":
            return math.ceil(steps - _WHOLE_TOL)
        if self.rounding == "floor":
            return math.floor(steps + _WHOLE_TOL)
        return int(math.floor(steps + 0.5))


DELAY_KEYWORDS = tuple(f.name for f in fields(DelayConfig))  # the one list of the delay keywords


class DelayKeywords(TypedDict, total=False):
    """The delay keywords as ``**kwargs`` (``Unpack[DelayKeywords]``) of every entry point that takes
    them; each becomes the :class:`DelayConfig` field of that name."""

    action_delay: DelayValue | None  # steps: one value, or per agent / policy id; or a delay model
    observation_delay: DelayValue | None  # whole steps, likewise
    action_delay_s: DelayValue | None  # the same in seconds (needs the env's ``dt``)
    observation_delay_s: DelayValue | None
    dt: float | None  # seconds per env step, where the env declares none
    initial_action: Any  # what fills each action queue at reset: one action, or per agent
    rounding: Rounding | None  # "ceil" | "floor" | "nearest": fractional delays that cannot be blended


def _is_whole(x: float) -> bool:
    return abs(x - round(x)) < _WHOLE_TOL


def _policy_lookup(agents: list, policy_of) -> dict[AgentID, PolicyID]:
    if policy_of is None:
        return {}
    if callable(policy_of):
        return {aid: policy_of(aid) for aid in agents}
    missing = [aid for aid in agents if aid not in policy_of]
    if missing:
        raise ValueError(f"the policy mapping leaves agents {missing} without a policy")
    return {aid: policy_of[aid] for aid in agents}


def _per_agent_values(value: Any, name: str, agents: list, policies: dict, scalar_types: tuple) -> dict:
    """Spreads ``value`` (one value, or a mapping keyed by agent or policy ids) over ``agents``."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        if not isinstance(value, scalar_types):
            one = "True, False" if bool in scalar_types else "a number"
            raise ValueError(f"{name} must be {one} or a mapping, got {value!r}")
        return {aid: value for aid in agents}
    out: dict = {}
    by_policy: dict[PolicyID, list] = {}
    for aid, pid in policies.items():
        by_policy.setdefault(pid, []).append(aid)
    for key, v in value.items():
        if key in agents:
            out[key] = v
        elif key in by_policy:
            for aid in by_policy[key]:
                out.setdefault(aid, v)
        else:
            known = f"agents {sorted(map(str, agents))}"
            if by_policy:
                known += f" or policies {sorted(map(str, by_policy))}"
            raise ValueError(f"{name} names unknown agent or policy {key!r} (value {v!r}); known: {known}")
    # An agent-keyed entry wins over a policy-keyed one; re-apply agent keys last.
    for key, v in value.items():
        if key in agents:
            out[key] = v
    return out


def _check_shared_policies(resolved: dict[AgentID, AgentDelay], policies: dict) -> None:
    first: dict[PolicyID, AgentID] = {}
    for aid, pid in policies.items():
        if pid not in first:
            first[pid] = aid
            continue
        ref, mine = resolved[first[pid]], resolved[aid]
        if ref.model != mine.model:
            raise ValueError(
                f"agents {first[pid]!r} and {aid!r} share policy {pid!r} but have different delay "
                f"models ({ref.model!r} vs {mine.model!r}); a policy has one delay"
            )
        if (ref.action_steps, ref.observation_steps) != (mine.action_steps, mine.observation_steps):
            raise ValueError(
                f"agents {first[pid]!r} and {aid!r} share policy {pid!r} but have different delays "
                f"(action {ref.action_steps:g} vs {mine.action_steps:g} steps, observation "
                f"{ref.observation_steps} vs {mine.observation_steps} steps); a policy has one delay"
            )


def check_episode_length(delays: Mapping[AgentID, AgentDelay], max_episode_steps: Any) -> None:
    """Rejects delays no shorter than the episode (an env's ``max_episode_steps``, if it declares
    one): an agent none of whose chosen actions would ever execute, or that would never see an
    observation after the first, would learn nothing.

    Raises:
        ValueError: naming the agent, its delay and the episode length.
    """
    if not isinstance(max_episode_steps, (int, np.integer)) or isinstance(max_episode_steps, bool):
        return
    for aid, d in delays.items():
        shortest = d.action_steps if d.model is None or d.model.conservative else d.model.low
        if shortest >= max_episode_steps:
            raise ValueError(
                f"agent {aid!r}: an action delay of {shortest:g} steps is not shorter than the episode "
                f"({max_episode_steps} steps): none of its chosen actions would ever execute"
            )
        if d.observation_steps >= max_episode_steps:
            raise ValueError(
                f"agent {aid!r}: an observation delay of {d.observation_steps} steps is not shorter than "
                f"the episode ({max_episode_steps} steps): it would never see an observation after "
                "the first"
            )


def resolve_awareness(
    aware: bool | Mapping[Hashable, bool],
    agents: Sequence[AgentID],
    policy_of: Mapping[AgentID, PolicyID] | None = None,
    *,
    name: str = "aware",
    default: bool = True,
) -> dict[AgentID, bool]:
    """Per agent: does it see its pending actions? ``aware`` is one bool or a mapping keyed by
    policy or agent ids (unnamed agents get ``default``); agents sharing a policy share its value.
    With ``name="observe_delay", default=False`` the same for ``observe_delay``."""
    agents = list(agents)
    policies = _policy_lookup(agents, policy_of)
    values = _per_agent_values(aware, name, agents, policies, scalar_types=(bool, np.bool_))
    what = "delay awareness" if name == "aware" else name
    out = {}
    for aid in agents:
        v = values.get(aid, default)
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"agent {aid!r}: {name} must be True or False, got {v!r}")
        out[aid] = bool(v)
    first: dict = {}
    for aid, pid in policies.items():
        if pid in first and out[first[pid]] != out[aid]:
            raise ValueError(f"agents {first[pid]!r} and {aid!r} share policy {pid!r} but differ in {what}")
        first.setdefault(pid, aid)
    return out


def resolve_spec(
    delays: Mapping[AgentID, AgentDelay],
    aware: bool | Mapping[Hashable, bool],
    observe_delay: bool | Mapping[Hashable, bool],
    agents: Sequence[AgentID],
    policy_of: Mapping[AgentID, PolicyID] | None = None,
) -> DelaySpec:
    """The :class:`DelaySpec` of resolved ``delays`` with ``aware`` and ``observe_delay`` resolved per agent."""
    return DelaySpec(delays, *resolve_flags(aware, observe_delay, agents, policy_of))


def resolve_flags(
    aware: bool | Mapping[Hashable, bool],
    observe_delay: bool | Mapping[Hashable, bool],
    agents: Sequence[AgentID],
    policy_of: Mapping[AgentID, PolicyID] | None = None,
) -> tuple[dict, dict]:
    """Per agent: (``aware``, ``observe_delay``) resolved (defaults True and False), checked per policy."""
    return (
        resolve_awareness(aware, agents, policy_of),
        resolve_awareness(observe_delay, agents, policy_of, name="observe_delay", default=False),
    )
