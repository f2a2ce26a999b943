"""Ray Tune callbacks of ``damarl train``: a live one-line-per-iteration table, and Ctrl-C that stops
an experiment resumably.

:class:`ProgressTable` prints, per trial result: env steps, training return (with exploration),
greedy return (only in iterations that evaluated) and seconds per iteration.

:class:`Interruption` makes the first Ctrl-C (SIGINT) or SIGTERM (what a cluster scheduler,
``timeout`` or a container stop sends) graceful: every running trial saves a checkpoint after its
current iteration, then Tune stops (as on its own SIGUSR1) and keeps the trials unfinished, so
``Tuner.restore`` (``damarl train FILE --resume``) continues each from that checkpoint. A second
signal stops at once (trials resume from their last periodic checkpoint, or from scratch).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from typing import TextIO

from ray.rllib.utils.annotations import override
from ray.tune import Callback
from ray.tune.result import SHOULD_CHECKPOINT

from rllib_damarl.tune import result_rows


class ProgressTable(Callback):
    """One line per trial iteration: trial, iteration, env steps, returns, seconds per iteration."""

    HEADER = f"{'trial':<36} {'iter':>5} {'env steps':>10} {'train return':>13} {'greedy return':>14} {'s/iter':>7}"

    def __init__(self, out: TextIO | None = None, header_every: int = 25):
        self.out = out
        self.header_every = header_every
        self._lines = 0

    def _print(self, text: str) -> None:
        print(text, file=self.out or sys.stdout, flush=True)

    @override(Callback)
    def on_trial_result(self, iteration: int, trials: list, trial, result: dict, **info) -> None:
        if self._lines % self.header_every == 0:
            self._print(self.HEADER)
        self._lines += 1
        greedy = result_rows.fresh_greedy_return(result, (result.get("config") or {}).get("evaluation_interval"))
        train, steps = result_rows.training_return(result), result_rows.env_steps(result)

        def number(value, width: int, digits: int = 2) -> str:
            return f"{value:>{width}.{digits}f}" if value is not None else f"{'-':>{width}}"

        self._print(
            f"{_short(trial):<36} {result.get('training_iteration', 0):>5} "
            f"{int(steps) if steps is not None else '-':>10} {number(train, 13)} {number(greedy, 14)} "
            f"{number(result.get('time_this_iter_s'), 7, 1)}"
        )

    @override(Callback)
    def on_trial_complete(self, iteration: int, trials: list, trial, **info) -> None:
        self._print(f"{_short(trial)}: finished")

    @override(Callback)
    def on_trial_error(self, iteration: int, trials: list, trial, **info) -> None:
        error = getattr(trial, "error_file", None)
        self._print(f"{_short(trial)}: FAILED" + (f" (see {error})" if error else ""))


def _short(trial) -> str:
    """The trial's id and its variant values, e.g. ``5c6b9_00001 action_delay=2``."""
    tag = getattr(trial, "experiment_tag", "") or ""
    text = f"{trial.trial_id} {tag.split('_', 1)[1] if '_' in tag else ''}".strip()
    return text if len(text) <= 36 else text[:35] + "…"


class Interruption(Callback):
    """First Ctrl-C (:meth:`request`): each running trial checkpoints after its current iteration,
    then Tune is stopped with its trials unfinished (resumable). See the module docstring."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.requested = False
        self.signal: int | None = None  # the signal that asked for it (None: asked in code)
        self.checkpointed: set[str] = set()
        self._stopping = False

    def request(self) -> None:
        self.requested = True

    @contextlib.contextmanager
    def handling_signals(self) -> Iterator[Interruption]:
        """Within: SIGINT and SIGTERM are ours, not Tune's (``TUNE_DISABLE_SIGINT_HANDLER``) or Ray's
        (``ray.init`` sets a SIGTERM handler that ends the process); the first is graceful, a second
        one a KeyboardInterrupt. The previous handlers are back afterwards. Main thread only."""
        previous_handlers = {s: signal.getsignal(s) for s in self.SIGNALS}
        previous_env = os.environ.get("TUNE_DISABLE_SIGINT_HANDLER")

        def again(signum, frame):
            raise KeyboardInterrupt

        def first(signum, frame):
            self.request()
            self.signal = signum
            name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
            print(
                f"\ninterrupted ({name}): each running trial saves a checkpoint after its current iteration, then "
                f"the run stops (resume with --resume; {name} again to quit now)",
                file=sys.stderr,
                flush=True,
            )
            for s in self.SIGNALS:
                signal.signal(s, again)

        os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"
        for s in self.SIGNALS:
            signal.signal(s, first)
        try:
            yield self
        finally:
            for s, handler in previous_handlers.items():
                signal.signal(s, handler)
            if previous_env is None:
                os.environ.pop("TUNE_DISABLE_SIGINT_HANDLER", None)
            else:
                os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = previous_env

    @override(Callback)
    def on_trial_result(self, iteration: int, trials: list, trial, result: dict, **info) -> None:
        if self.requested:
            result[SHOULD_CHECKPOINT] = True  # Tune reads it after the callbacks (callbacks may edit results)

    @override(Callback)
    def on_checkpoint(self, iteration: int, trials: list, trial, checkpoint, **info) -> None:
        if self.requested:
            self.checkpointed.add(trial.trial_id)

    @override(Callback)
    def on_step_end(self, iteration: int, trials: list, **info) -> None:
        if not self.requested or self._stopping:
            return
        if all(t.trial_id in self.checkpointed for t in trials if t.status == "RUNNING"):
            self._stopping = True
            os.kill(os.getpid(), signal.SIGUSR1)  # Tune's own stop: trials stay unfinished, state saved

    def __getstate__(self) -> dict:  # Tune pickles run_config callbacks into its experiment state
        return {"requested": False, "signal": None, "checkpointed": set(), "_stopping": False}
