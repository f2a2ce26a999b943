"""Running a campaign: every trial without a result file (and not running right now), ``jobs`` at a
time, then the steps that play the finished trials (Table II's cross-play, the delay models' tests).

Trials run each in its own process with its own embedded Ray (``address=None``;
:mod:`~reproduction.training`), or as Ray tasks of one CPU each on a running cluster
(``address="auto"``; the driver holds each trial's running marker and sends and receives the policy
modules, :mod:`~reproduction.packing`). A trial writes ``docs/data/reproduction/<campaign>/<trial>.json``
when it ends. A local trial also saves a resume point every ``resume_every_s`` seconds of training
(:mod:`~reproduction.resume`), so a stopped run loses at most that much of each trial in progress:
the next ``run`` continues them from their resume points, bit for bit as if they had not stopped,
when the code (git commit) and the trial's definition are unchanged, and starts them again
otherwise. SIGTERM or SIGINT (Ctrl-C) to ``run`` stops its trials after their iterations in
progress, each with a resume point; so does ``time_limit_s``, which also starts no trial that would
not end in time (:func:`~reproduction.status.time_left_s`). Trials on a cluster restart from scratch.
"""

from __future__ import annotations

import fnmatch
import math
import os
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import ray

from reproduction.crossplay import run_crossplay
from reproduction.delay_tests import run_delay_tests
from reproduction.markers import claim, is_running, running_marker, write_marker
from reproduction.packing import loaded_modules, pack_kept_modules, unpack_modules, with_loaded_modules
from reproduction.records import (
    REPOSITORY,
    ROOT,
    experiment_of,
    git_state,
    is_finished,
    read_result,
    work_dir,
    write_result,
)
from reproduction.resume import resume_progress
from reproduction.status import finished_wall_times, time_left_s
from reproduction.training import RESUME_EVERY_S, TrialStopped, run_trial, trial_command
from reproduction.trials import Trial, trials

_clock = time.time  # what a time limit is measured by

# What runs after a campaign's trials, on those that have finished (from their committed modules).
AFTER_TRIALS: dict[str, Callable[[Path, Callable[[str], None]], list[Path]]] = {
    "table2": run_crossplay,  # the cross-play of every delay whose trials have all finished
    "delay-models": run_delay_tests,  # every finished run under the test delays
}


def pending(campaign: str, root: Path = ROOT, only: str | None = None) -> list[Trial]:
    out = [t for t in trials(campaign) if not is_finished(t, root)]
    return [t for t in out if only is None or fnmatch.fnmatchcase(t.name, only)]


def run(
    campaign: str,
    *,
    jobs: int | None = None,
    address: str | None = None,
    only: str | None = None,
    root: Path = ROOT,
    limit: int | None = None,
    resume_every_s: float | None = RESUME_EVERY_S,
    time_limit_s: float | None = None,
    log: Callable[[str], None] = print,
) -> int:
    """Runs the campaign's unfinished trials (local ones from their resume points, see the module
    docstring; ``resume_every_s`` None: none); returns how many failed.

    ``time_limit_s`` (local runs): start no trial that would end after this many seconds from now
    (by :func:`~reproduction.status.time_left_s`), and when they have passed, stop the running trials
    with their resume points (the next run continues them).
    """
    if resume_every_s is not None and not (math.isfinite(resume_every_s) and resume_every_s >= 0):
        raise ValueError(f"resume_every_s must be >= 0 or None, got {resume_every_s}")
    if limit is not None and limit < 1:
        raise ValueError(f"limit must be >= 1 trials or None, got {limit}")
    if time_limit_s is not None and (not (math.isfinite(time_limit_s) and time_limit_s > 0) or address):
        raise ValueError(
            f"time_limit_s must be > 0 and is for local runs (no address), got {time_limit_s}"
            + (f" with address {address!r}" if address else "")
        )
    deadline = None if time_limit_s is None else _clock() + time_limit_s
    todo = [t for t in pending(campaign, root, only) if not is_running(t, root)]
    if limit is not None:
        todo = todo[:limit]
    jobs = jobs or os.cpu_count() or 1
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    log(
        f"campaign {campaign}: {len(todo)} trial(s) to run, {jobs} at a time"
        + (f" on the Ray cluster at {address}" if address else "")
    )
    for t in todo:
        experiment_of(t, root)  # fail now, not hours later, on a broken tuned example
    failed = 0
    if todo:
        failed = (
            _run_on_cluster(todo, jobs, address, root, log)
            if address
            else _run_local(todo, jobs, root, log, resume_every_s, deadline)
        )
    if campaign in AFTER_TRIALS:
        AFTER_TRIALS[campaign](root, log)
    return failed


def run_campaigns(
    campaigns: list[str], *, time_limit_s: float | None = None, log: Callable[[str], None] = print, **kwargs
) -> int:
    """Runs the campaigns one after another, each as :func:`run` (the other keyword arguments go to
    every one); returns how many trials failed in all. A time limit spans them all: each campaign
    gets what is left of it when it begins (so one whose trials are shorter can still use the end of
    it), and none begins once it has passed."""
    deadline = None if time_limit_s is None else _clock() + time_limit_s
    failed = 0
    for i, campaign in enumerate(campaigns):
        left = None if deadline is None else deadline - _clock()
        if left is not None and left <= 0:
            log(f"time limit: not starting campaign{'s' if len(campaigns) - i > 1 else ''} {', '.join(campaigns[i:])}")
            break
        failed += run(campaign, time_limit_s=left, log=log, **kwargs)
    return failed


# -- what both schedulers share ---------------------------------------------------------------------
def _next_trial(queue: list[Trial], running: dict, root: Path, log: Callable[[str], None]) -> tuple[Trial | None, int]:
    """The next queued trial whose needs are met (taken off ``queue``), and how many were skipped:
    when none is ready and nothing is running that could finish what they need, the rest."""
    trial = next((t for t in queue if _ready(t, root)), None)
    if trial is not None:
        queue.remove(trial)
        return trial, 0
    if not queue or running:
        return None, 0
    for t in queue:
        log(f"SKIPPED {t.name}: it needs {t.needs} to finish first")
    skipped = len(queue)
    queue.clear()
    return None, skipped


def _ready(trial: Trial, root: Path) -> bool:
    """Whether every trial this one needs has its result file."""
    by_name = {t.name: t for t in trials(trial.campaign)}
    return all(is_finished(by_name[n], root) for n in trial.needs)


def _start_ready(
    queue: list[Trial],
    running: dict,
    jobs: int,
    root: Path,
    log: Callable[[str], None],
    start: Callable[[Trial], None],
) -> int:
    """Starts queued trials whose needs are met (``start`` adds each to ``running``, or declines it)
    until ``jobs`` run or none is ready; one that another ``run`` of the campaign took meanwhile is
    dropped. Returns how many were skipped (see :func:`_next_trial`)."""
    skipped = 0
    while len(running) < jobs:
        trial, n = _next_trial(queue, running, root, log)
        skipped += n
        if trial is None:
            break
        if is_finished(trial, root) or is_running(trial, root):
            continue  # another `run` of this campaign took it meanwhile
        start(trial)
    return skipped


# -- local processes --------------------------------------------------------------------------------
def _terminate(signum, frame):
    raise SystemExit(128 + signum)  # so that the run's ``finally`` ends the trials it started


TRIAL_HASH_SEED = "0"  # every trial process's PYTHONHASHSEED


def _child_env() -> dict:
    """A trial process's environment: this checkout's ``reproduction`` importable from any root, and
    one hash seed for all (RLlib's MultiAgentEpisode iterates sets of agent ids, so a PPO run's
    sampling and minibatch order follow Python's string hashing: with it fixed, a trial repeats and
    continues from its resume point bit for bit)."""
    paths = [str(REPOSITORY), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths)), "PYTHONHASHSEED": TRIAL_HASH_SEED}


def _run_local(
    todo: list[Trial],
    jobs: int,
    root: Path,
    log: Callable[[str], None],
    resume_every_s: float | None = RESUME_EVERY_S,
    deadline: float | None = None,
) -> int:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    running: dict[str, tuple[Trial, subprocess.Popen, IO[str]]] = {}
    failed = 0
    queue = list(todo)
    stopping = False

    def start(trial: Trial) -> None:
        if deadline is not None:
            expected = time_left_s(trial, finished_wall_times(trial.campaign, root), resume_progress(trial, root))
            if expected is not None and _clock() + expected > deadline:
                log(
                    f"not starting {trial.name}: it needs about {expected / 60:.0f} min, "
                    f"{max(deadline - _clock(), 0) / 60:.0f} min are left"
                )
                return
        if claim(trial, root, os.getpid()) is None:  # another `run` took it after it was picked
            return
        wd = work_dir(trial, root)
        logfile = open(wd / "log.txt", "a")  # a resumed trial's log goes on
        proc = subprocess.Popen(
            trial_command(trial, root, resume_every_s),
            stdout=logfile,
            stderr=subprocess.STDOUT,
            cwd=root,
            env=_child_env(),
        )
        write_marker(trial, root, proc.pid)  # the trial's own process holds it from now
        running[trial.name] = (trial, proc, logfile)
        log(f"started {trial.name} (pid {proc.pid}, log {wd / 'log.txt'})")

    try:
        while queue or running:
            if deadline is not None and _clock() >= deadline and not stopping:
                stopping = True
                queue.clear()
                if running:
                    log(f"time limit: stopping {', '.join(running)} after their iterations in progress")
                for _, proc, _ in running.values():
                    proc.terminate()  # the trial saves a resume point and exits
            failed += _start_ready(queue, running, jobs, root, log, start)
            time.sleep(2)
            for name, (trial, proc, logfile) in list(running.items()):
                if proc.poll() is None:
                    continue
                logfile.close()
                del running[name]
                record = read_result(trial, root) if proc.returncode == 0 else None
                if record is not None:
                    log(
                        f"finished {name} in {record['wall_s']:.0f} s: greedy team return "
                        f"{record['final_eval']['team_return']['mean']:.2f}"
                    )
                elif proc.returncode == TrialStopped.EXIT_CODE:
                    progress = resume_progress(trial, root)
                    log(
                        f"stopped {name}"
                        + (
                            f" at {progress['curve'][-1]['env_steps']} env steps: the next run "
                            "continues it from its resume point"
                            if progress and progress["curve"]
                            else ": the next run starts it again"
                        )
                    )
                else:
                    failed += 1
                    tail = (work_dir(trial, root) / "log.txt").read_text().strip().splitlines()[-3:]
                    log(f"FAILED {name} (exit {proc.returncode}): " + " | ".join(tail))
    finally:
        for trial, proc, logfile in running.values():  # interrupted: end the trials this run started
            proc.terminate()
            proc.wait()
            logfile.close()
            running_marker(trial, root).unlink(missing_ok=True)
    return failed


# -- a Ray cluster ----------------------------------------------------------------------------------
@ray.remote(num_cpus=1)
def _remote_trial(spec: dict, experiment: dict, loaded: bytes | None) -> dict:
    """A trial as a Ray task: trained in a fresh temporary directory (nothing to resume), the modules
    it starts from as the driver sent them, its kept modules sent back (the checkpoint is on the
    worker's disk)."""
    trial = Trial.from_spec(spec)
    workdir = Path(tempfile.mkdtemp(prefix=f"damarl-{trial.name}-"))
    record = run_trial(
        trial,
        with_loaded_modules(experiment, loaded, workdir / "loaded"),
        workdir,
        own_ray=False,
        resume_every_s=None,
    )
    record["modules_dir"] = pack_kept_modules(trial, record["checkpoint"])
    return record


def _run_on_cluster(todo: list[Trial], jobs: int, address: str, root: Path, log: Callable[[str], None]) -> int:
    owns = not ray.is_initialized()
    if owns:
        ray.init(address=address)
    failed, git = 0, git_state(root)
    queue: list[Trial] = list(todo)
    running: dict[Any, tuple[Trial, dict]] = {}

    def start(trial: Trial) -> None:
        experiment = experiment_of(trial, root)
        if claim(trial, root, os.getpid()) is None:  # this driver holds it while its task runs
            return
        running[_remote_trial.remote(trial.spec(), experiment, loaded_modules(experiment))] = trial, experiment
        log(f"submitted {trial.name}")

    try:
        while queue or running:
            failed += _start_ready(queue, running, jobs, root, log, start)
            if not running:
                continue
            done, _ = ray.wait(list(running), num_returns=1)
            trial, experiment = running.pop(done[0])
            try:
                record = ray.get(done[0])
            except Exception as e:  # noqa: BLE001 - report the trial and go on with the others
                failed += 1
                cause = getattr(e, "cause", None) or e  # a RayTaskError's first line names only the task
                log(f"FAILED {trial.name}: {type(cause).__name__}: {(str(cause).strip().splitlines() or [''])[0]}")
                running_marker(trial, root).unlink(missing_ok=True)
                continue
            record["git"] = git  # the driver's checkout, which defined the trial
            record["experiment"] = experiment  # as the driver defined it (the worker's paths are gone)
            packed = record.pop("modules_dir")
            if packed:
                unpack_modules(trial, packed, root)
            write_result(trial, record, root)
            running_marker(trial, root).unlink(missing_ok=True)
            log(f"finished {trial.name} in {record['wall_s']:.0f} s")
    finally:
        for trial, _ in running.values():  # interrupted: Ray ends the tasks of a driver that goes
            running_marker(trial, root).unlink(missing_ok=True)
        if owns:
            ray.shutdown()
    return failed
