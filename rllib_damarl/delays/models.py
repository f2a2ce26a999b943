"""Delay models: how many env steps an agent's action takes to reach its actuator.

* :class:`ConstantDelay` ``(steps)``: every action arrives ``steps`` steps after it was chosen (a
  float for Box actions blends, see :mod:`rllib_damarl.delays.config`). A plain number means this.
* :class:`RandomDelay` ``(low, high, *, per="episode" | "step", probs=None, conservative=False,
  shared=False)``: whole steps in ``low..high`` (inclusive), uniform or with the categorical
  table ``probs`` over ``low..high``.

  - ``per="episode"``: each episode draws one delay at reset; within the episode it is a constant
    delay.
  - ``per="step"``: every action draws its own delay when it is chosen and arrives that many steps
    later. **The executed-action rule** (Bouteiller et al. 2021, most recent wins): at each step the
    env executes the most recently *chosen* action among those that have arrived; an action that
    arrives after a more recently chosen one is dropped; until any action has arrived the initial
    action runs (and keeps running while nothing newer arrives: the actuator holds its last input).
  - ``conservative=True`` (Lee et al. 2025): an actuator-side buffer holds every action until
    ``high`` steps after it was chosen, so the world executes the constant delay ``high``, whatever
    was drawn.
  - ``shared=True``: all agents with this model draw one delay together (per episode or per step)
    instead of each its own.

Every step, ``infos[agent]["action_delay"]`` is the delay of the action chosen at that step (for
``per="episode"``, the episode's delay; with ``conservative``, the ``high`` it executes at). The
delay-aware observation of a random delay has a fixed width: the last ``high`` chosen actions
(plus the observation delay's), oldest first, padded with the initial action at episode start.
Observation delays are constant.

In a YAML (or any plain mapping) a model is written ``{uniform: [0, 4]}``, with optional ``per``,
``probs``, ``conservative`` and ``shared`` keys, or ``{constant: 2}``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from difflib import get_close_matches
from typing import Any, Literal

import numpy as np
from ray.rllib.utils.annotations import override

MODEL_KEYS = {"constant", "uniform", "per", "probs", "conservative", "shared"}


class DelayModel:
    """Base of the delay models (see the module docstring)."""

    @property
    def max_steps(self) -> float:
        """The longest delay: what the delay-aware observation's width is built for."""
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class ConstantDelay(DelayModel):
    steps: float

    def __post_init__(self):
        if (
            isinstance(self.steps, bool)
            or not isinstance(self.steps, (int, float, np.number))
            or not math.isfinite(self.steps)
            or self.steps < 0
        ):
            raise ValueError(f"ConstantDelay(steps) needs a finite number of steps >= 0, got {self.steps!r}")

    @property
    @override(DelayModel)
    def max_steps(self) -> float:
        return float(self.steps)


@dataclasses.dataclass(frozen=True)
class RandomDelay(DelayModel):
    low: int
    high: int
    per: Literal["episode", "step"] = "episode"
    probs: Sequence[float] | None = None
    conservative: bool = False
    shared: bool = False

    def __post_init__(self):
        for name in ("low", "high"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"RandomDelay({name}) must be a whole number of steps >= 0, got {v!r}")
        if self.high < self.low:
            raise ValueError(f"RandomDelay needs low <= high, got low={self.low}, high={self.high} (an empty range)")
        if self.per not in ("episode", "step"):
            raise ValueError(f"RandomDelay(per) must be 'episode' or 'step', got {self.per!r}")
        if self.probs is not None:
            n = self.high - self.low + 1
            try:
                p = np.asarray(self.probs, float)
            except (TypeError, ValueError):
                raise ValueError(
                    f"RandomDelay(probs) must be {n} probabilities (one per delay {self.low}..{self.high}) "
                    f"summing to 1, got {self.probs!r}"
                ) from None
            if (
                p.shape != (n,)
                or not np.isfinite(p).all()
                or (p < 0).any()
                or not math.isclose(p.sum(), 1.0, abs_tol=1e-6)
            ):
                raise ValueError(
                    f"RandomDelay(probs) must be {n} probabilities (one per delay {self.low}..{self.high}) "
                    f"summing to 1, got {list(self.probs)!r}"
                )
            object.__setattr__(self, "probs", tuple(float(x) for x in p))
        for name in ("conservative", "shared"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"RandomDelay({name}) must be True or False, got {getattr(self, name)!r}")
        object.__setattr__(self, "low", int(self.low))
        object.__setattr__(self, "high", int(self.high))

    @property
    @override(DelayModel)
    def max_steps(self) -> float:
        return float(self.high)

    @property
    def random(self) -> bool:
        """Whether the world's execution depends on the draws (not with ``conservative``)."""
        return not self.conservative and self.high > self.low

    def draw(self, rng: np.random.Generator) -> int:
        if self.probs is None:
            return int(rng.integers(self.low, self.high + 1))
        return int(self.low + rng.choice(len(self.probs), p=self.probs))


def parse_model(value: Any) -> Any:
    """A delay value as given (a number, a DelayModel, or a ``{uniform: ...}`` / ``{constant: ...}``
    mapping): a mapping is turned into its model; anything else is returned as it is."""
    if isinstance(value, Mapping) and {"constant", "uniform"} & set(value) and set(value) - MODEL_KEYS:
        named = []
        for key in sorted(map(str, set(value) - MODEL_KEYS)):
            close = get_close_matches(key, MODEL_KEYS, 1)
            named.append(f"{key!r} (did you mean {close[0]!r}?)" if close else repr(key))
        raise ValueError(
            f"a delay model takes the keys {sorted(MODEL_KEYS)}; {value!r} has unknown key(s) {', '.join(named)}"
        )
    if not is_model_mapping(value):
        return value
    v = dict(value)
    if "constant" in v:
        if set(v) != {"constant"}:
            raise ValueError(f"a constant delay takes only 'constant', got {value!r}")
        return ConstantDelay(v["constant"])
    if "uniform" not in v:
        raise ValueError(f"a random delay needs 'uniform: [low, high]', got {value!r}")
    bounds = v.pop("uniform")
    if not isinstance(bounds, (list, tuple)) or len(bounds) != 2:
        raise ValueError(f"'uniform' takes [low, high] (whole steps, inclusive), got {bounds!r}")
    return RandomDelay(bounds[0], bounds[1], **v)


def is_model_mapping(value: Any) -> bool:
    return (
        isinstance(value, Mapping)
        and bool(value)
        and set(value) <= MODEL_KEYS
        and bool({"constant", "uniform"} & set(value))
    )
