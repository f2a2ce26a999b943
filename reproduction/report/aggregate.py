"""The field's aggregate view of many small cells (``rliable``: Agarwal et al., "Deep Reinforcement
Learning at the Edge of the Statistical Precipice", NeurIPS 2021): over tasks x seeds, the
probability of improvement P(X > Y) and the interquartile mean (IQM) of a normalized score, each with
a stratified-bootstrap 95% interval (seeds resampled within each task), and performance profiles.

A *task* is a cell without its variant (e.g. navigation, dt 0.1 s, k=4); X and Y are two variants
run on the same tasks. rliable needs as many runs per task: each task contributes the seeds that
every compared variant has in it (a campaign still running is aggregated over its common seeds).
The normalized score of a run is ``(x - random) / (reference - random)`` per task, with the task's
random policy (:mod:`reproduction.baselines`) and a reference named where it is used.
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rliable import library as rly
from rliable import metrics

from rllib_damarl.analysis.plotting import pyplot

REPS = 2_000  # bootstrap replications (the intervals' ends move by about 0.01 between seeds of the bootstrap)
SEED = 0  # of the bootstrap, so the report is the same on every run


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its stratified-bootstrap 95% interval, over ``tasks`` tasks of ``runs``
    runs each."""

    value: float
    low: float
    high: float
    tasks: int
    runs: int

    def __str__(self) -> str:
        return f"{self.value:.2f} [{self.low:.2f}, {self.high:.2f}]"


def _rng() -> np.random.RandomState:
    return np.random.RandomState(SEED)


def _estimate(score_dict: dict, func, reps: int) -> tuple[dict, dict]:
    """rliable's stratified bootstrap (arch underneath: its warning that ``random_state`` is deprecated
    is about arch's own API, which rliable 1.2 still uses; the seeded state keeps the page reproducible)."""
    with warnings.catch_warnings(), _seeded_global_numpy():
        warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
        return rly.get_interval_estimates(score_dict, func, reps=reps, random_state=_rng())


@contextlib.contextmanager
def _seeded_global_numpy():
    """numpy's global generator seeded with :data:`SEED` for the duration (and restored after): rliable
    1.2 draws its stratified resamples with ``np.random.choice``, whatever ``random_state`` says."""
    state = np.random.get_state()
    np.random.seed(SEED)
    try:
        yield
    finally:
        np.random.set_state(state)


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = REPS) -> Estimate:
    """P(X > Y): for a task, the chance that a run of X scores above a run of Y (ties count half:
    the Mann-Whitney U statistic over runs x runs), averaged over tasks. ``x``, ``y``: (runs, tasks)."""
    x, y = _matrix(x), _matrix(y)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"P(X > Y) needs the same tasks for both, got {x.shape[1]} and {y.shape[1]}")
    point, interval = _estimate({"x,y": (x, y)}, lambda a, b: np.array([_improvement(a, b)]), reps)
    return Estimate(
        float(point["x,y"][0]),
        float(interval["x,y"][0, 0]),
        float(interval["x,y"][1, 0]),
        x.shape[1],
        min(x.shape[0], y.shape[0]),
    )


def _improvement(x: np.ndarray, y: np.ndarray) -> float:
    """``rliable.metrics.probability_of_improvement`` (its Mann-Whitney U per task, over runs x runs),
    vectorized: SciPy's U per task per bootstrap draw took 30 ms for 40 tasks (the tests check that
    both agree)."""
    wins = (x[:, None, :] > y[None, :, :]) + 0.5 * (x[:, None, :] == y[None, :, :])
    return float(wins.mean(axis=(0, 1)).mean())


def iqm(scores: np.ndarray, reps: int = REPS) -> Estimate:
    """The interquartile mean of ``scores`` (runs, tasks) pooled over runs and tasks."""
    s = _matrix(scores)
    point, interval = _estimate({"s": s}, lambda a: np.array([metrics.aggregate_iqm(a)]), reps)
    return Estimate(
        float(point["s"][0]), float(interval["s"][0, 0]), float(interval["s"][1, 0]), s.shape[1], s.shape[0]
    )


def normalized(x, random: float, reference: float) -> np.ndarray:
    """``(x - random) / (reference - random)``: 0 is the random policy, 1 the reference."""
    if reference == random:
        raise ValueError(f"cannot normalize: the reference equals the random policy ({reference})")
    return (np.asarray(x, float) - random) / (reference - random)


def performance_profiles(score_dict: dict[str, np.ndarray], out: Path, xlabel: str, taus=None) -> Path:
    """Performance profiles (the fraction of runs whose normalized score exceeds tau, with 95%
    stratified-bootstrap bands), one line per variant, as a PNG."""
    plt = pyplot()
    scores = {k: _matrix(v) for k, v in score_dict.items()}
    if taus is None:
        lo = min(float(v.min()) for v in scores.values())
        hi = max(float(v.max()) for v in scores.values())
        taus = np.linspace(min(lo, 0.0), max(hi, 1.0), 81)
    with _seeded_global_numpy():  # the profiles' bands too
        profiles, bands = rly.create_performance_profile(scores, taus, reps=2000)
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in scores:
        ax.plot(taus, profiles[name], label=name)
        ax.fill_between(taus, bands[name][0], bands[name][1], alpha=0.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of runs with score > tau")
    ax.grid(alpha=0.3)
    ax.legend()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _matrix(a) -> np.ndarray:
    m = np.asarray(a, float)
    if m.ndim != 2 or m.shape[0] < 1 or m.shape[1] < 1:
        raise ValueError(f"expected a (runs, tasks) matrix, got shape {m.shape}")
    if not np.isfinite(m).all():
        raise ValueError("scores must be finite")
    return m
