"""Stop conditions (``stop: {num_env_steps_sampled_lifetime: 625000}``): checked before a run, and
applied to results so that a condition on a metric the results do not have is an error, not a run
that never stops (Tune alone ignores it).

A key is a result key, flattened with ``/`` as Tune does (``env_runners/episode_return_mean``), or
a key of ``env_runners`` given alone (``episode_return_mean``). A run stops at the first result in
which any condition's value is >= its bound.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from ray import tune
from ray.rllib.utils.annotations import override


class UnknownStopMetric(KeyError):
    """A stop condition on a metric the training results do not have."""

    def __str__(self) -> str:
        return str(self.args[0])


def check_stop(stop: Mapping[str, Any]) -> dict:
    """``stop`` with every key and bound checked: a key without an empty part between its ``/``, a
    bound that is a finite number > 0 (a bound of 0 or less would stop a run before it trains)."""
    out = {}
    for key, bound in stop.items():
        if not all(str(key).split("/")):
            raise ValueError(f"stop condition {key!r}: an empty part between slashes (give a result key, a/b)")
        if isinstance(bound, bool) or not isinstance(bound, (int, float)) or not math.isfinite(bound):
            raise ValueError(f"stop condition {key}={bound!r}: the bound must be a number")
        if bound <= 0:
            raise ValueError(
                f"stop condition {key}={bound!r}: the bound must be > 0 (the run would stop before training)"
            )
        out[str(key)] = bound
    return out


def lookup(result: Mapping, key: str) -> Any:
    """A result value by Tune's flattened key (``a/b``), or by a top-level / env_runners key."""
    node: Any = result
    for part in key.split("/"):
        if not isinstance(node, Mapping) or part not in node:
            node = None
            break
        node = node[part]
    if node is None and "/" not in key:
        node = result.get("env_runners", {}).get(key)
    return node


def reached(result: Mapping, stop: Mapping[str, Any]) -> bool:
    """Whether ``result`` meets any stop condition.

    Raises:
        UnknownStopMetric: for a condition whose metric is not in the results.
    """
    values = {key: lookup(result, key) for key in stop}
    missing = [key for key, value in values.items() if value is None]
    if missing:
        raise UnknownStopMetric(
            f"stop condition {missing[0]!r} is not in the training results (they have e.g. "
            "training_iteration, num_env_steps_sampled_lifetime, env_runners/episode_return_mean)"
        )
    return any(values[key] >= bound for key, bound in stop.items())


class StopOn(tune.Stopper):
    """A Tune stopper for :func:`reached` (``tune.RunConfig(stop=StopOn({...}))``). A condition on an
    unknown metric stops the whole experiment at its first result and is kept in :attr:`error`
    (Tune would wrap an exception raised here in a traceback)."""

    def __init__(self, stop: Mapping[str, Any]):
        self.stop = check_stop(stop)
        self.error: UnknownStopMetric | None = None

    def __call__(self, trial_id: str, result: dict) -> bool:
        try:
            return reached(result, self.stop)
        except UnknownStopMetric as e:
            self.error = e
            return True

    @override(tune.Stopper)
    def stop_all(self) -> bool:
        return self.error is not None
