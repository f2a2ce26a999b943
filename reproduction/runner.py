"""Running a campaign: one result file per finished trial, resumable, trials in parallel.

* ``run``: every trial of the campaign without a result file (and not running right now) is
  trained from scratch, ``jobs`` at a time, each in its own process with its own embedded Ray
  (``address=None``), or as Ray tasks of one CPU each on a running cluster (``address="auto"``;
  the driver holds each trial's running marker and sends and receives the policy modules).
  A trial writes ``docs/data/reproduction/<campaign>/<trial>.json`` when it ends. A local trial
  also saves a resume point every ``resume_every_s`` seconds of training (the whole learning and
  sampling state: weights, optimizers, the replay buffer, the sub-envs mid-episode, every random
  generator, the learning curve so far), so a stopped run loses at most that much of each trial in
  progress: the next ``run`` continues them from their resume points, bit for bit as if they had
  not stopped, when the code (git commit) and the trial's definition are unchanged, and starts
  them again otherwise. SIGTERM or SIGINT (Ctrl-C) to ``run`` stops its trials after their
  iterations in progress, each with a resume point; so does ``time_limit_s``, which also starts no
  trial that would not end in time. Trials on a cluster restart from scratch.
* ``status``: finished / running / pending trials per cell, and the wall time they took.

A trial (:func:`run_trial`): build the tuned example with the trial's overrides, train until the
experiment's stop condition (recording the learning curve: training return every iteration, the
greedy evaluation return whenever the YAML's ``evaluation_interval`` runs one), checkpoint, then
evaluate the checkpoint greedily on :data:`FINAL_EVAL_EPISODES` episodes from the fixed seed
:data:`FINAL_EVAL_SEED`. Checkpoints and logs stay under ``results/campaign/`` (not committed).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from reproduction.trials import FINAL_EVAL_EPISODES, FINAL_EVAL_SEED, Trial, kept_module, trials
from rllib_damarl.integration.local_ray import start_local_ray
from rllib_damarl.tune.stop_conditions import reached

SCHEMA = 1
REPOSITORY = Path(__file__).resolve().parents[1]  # the checkout this code is in
ROOT = REPOSITORY  # where campaigns read tuned examples and write results (tests pass another)
RESUME_EVERY_S = 600.0  # a local trial's resume point: every 10 minutes of training
_clock = time.time  # what a time limit is measured by


def result_path(trial: Trial, root: Path = ROOT) -> Path:
    return root / "docs" / "data" / "reproduction" / trial.campaign / f"{trial.name}.json"


def work_dir(trial: Trial, root: Path = ROOT) -> Path:
    return root / "results" / "campaign" / trial.campaign / trial.name


def experiment_of(trial: Trial, root: Path = ROOT) -> dict:
    """The trial's experiment: the tuned example's, with the trial's overrides set."""
    from rllib_damarl.tune import experiment_file as ef

    path = root / trial.file
    if not path.is_file():
        raise FileNotFoundError(f"{path}: campaigns run from a source checkout (tuned_examples/, docs/)")
    exp = copy.deepcopy(ef.load(path)[trial.experiment])
    exp.setdefault("config", {})
    for key, value in trial.overrides.items():
        ef.set_dotted(exp["config"], key, value)
    exp["stop"] = {**(exp.get("stop") or {}), **trial.stop}
    loads = exp["config"].get("load_policies") or {}
    exp["config"]["load_policies"] = {pid: str(root / path) for pid, path in loads.items()} or None
    if exp["config"]["load_policies"] is None:
        del exp["config"]["load_policies"]
    return exp


def _number(v) -> float | None:
    try:
        return None if v is None else round(float(v), 4)
    except (TypeError, ValueError):
        return None


def _task_metrics(env_runner_results: dict) -> dict:
    """The EpisodeMetrics of an env-runner result (touches, success/crash/stuck rates)."""
    keys = ("touches_per_episode", "success_rate", "crash_rate", "stuck_rate")
    return {k: _number(env_runner_results[k]) for k in keys if k in env_runner_results}


def git_state(root: Path = ROOT) -> dict:
    def git(*args) -> str:
        try:
            return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return ""

    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "rllib_damarl")
    return {"commit": git("rev-parse", "HEAD") or None, "dirty": bool(dirty)}


def _resume_dir(workdir: Path) -> Path:
    return workdir / "resume"


def _resume_point(trial: Trial, experiment: dict, workdir: Path, git: dict, log) -> dict | None:
    """The trial's last resume point (its progress record), if one exists that this code can
    continue; a stale one (another commit or trial definition) is deleted."""
    import shutil

    point, old = _resume_dir(workdir), workdir / "resume.old"
    if not point.exists() and old.exists():  # stopped between the two renames of a save
        old.rename(point)
    try:
        progress = json.loads((point / "progress.json").read_text())
    except (OSError, ValueError):
        shutil.rmtree(point, ignore_errors=True)
        return None
    same = json.loads(json.dumps({"trial": trial.spec(), "experiment": experiment}))
    why = (
        "the trial's definition changed"
        if {k: progress.get(k) for k in same} != same
        else f"it was saved by the code at {progress.get('git')}, this is {git}"
        if progress.get("git") != git
        else None
    )
    if why is not None:
        log(f"{trial.name}: not resuming from {point} ({why}): training from scratch")
        shutil.rmtree(point)
        return None
    return progress


def _save_resume_point(algo, workdir: Path, progress: dict) -> None:
    """Writes the resume point next to the last one, then swaps them (a stop at any moment leaves
    one whole resume point)."""
    import shutil

    point, tmp, old = _resume_dir(workdir), workdir / "resume.tmp", workdir / "resume.old"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        algo.save_to_path(str(tmp / "checkpoint"))
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    write_json(tmp / "progress.json", progress)
    shutil.rmtree(old, ignore_errors=True)
    if point.exists():
        point.rename(old)
    tmp.rename(point)
    shutil.rmtree(old, ignore_errors=True)


class TrialStopped(Exception):
    """A trial asked to stop (SIGTERM or SIGINT with ``stop_on_signals``) stopped after an iteration, its
    resume point saved."""

    EXIT_CODE = 3  # of a trial process that stopped so


def run_trial(
    trial: Trial,
    experiment: dict,
    workdir: Path,
    *,
    own_ray: bool = True,
    resume_every_s: float | None = RESUME_EVERY_S,
    stop_on_signals: bool = False,
    log: Callable[[str], None] = print,
) -> dict:
    """Trains and evaluates one trial; returns its result record (see the module docstring).

    ``resume_every_s``: save a resume point after the first iteration that ends this many seconds
    of training after the last one (None: never; a trial then also ignores an existing one).
    ``stop_on_signals`` (in the main thread of a trial's own process): SIGTERM or SIGINT make the
    trial stop after the iteration in progress: it saves a resume point (if it saves any) and raises
    :class:`TrialStopped`. (Installed after Ray starts: ``ray.init`` sets its own SIGTERM handler.)
    """
    import ray
    import torch

    from rllib_damarl.algorithms.dama_ddpg import (
        COMPONENT_ENV_RUNNER_ENVS,
        COMPONENT_JOINT_REPLAY_BUFFER,
        JointEnvRunner,
    )
    from rllib_damarl.analysis import evaluation
    from rllib_damarl.tune import experiment_file as ef

    torch.set_num_threads(1)
    config = ef.build_config(trial.experiment, experiment)
    workdir.mkdir(parents=True, exist_ok=True)
    git = git_state()  # the code it starts with
    lean = isinstance(config.env_runner_cls, type) and issubclass(config.env_runner_cls, JointEnvRunner)
    if resume_every_s is not None and not lean:
        log(f"{trial.name}: no resume points (they need the lean sampling path, JointEnvRunner)")
        resume_every_s = None
    progress = _resume_point(trial, experiment, workdir, git, log) if resume_every_s is not None else None
    if resume_every_s is not None:  # the sampling state too, in resume points only (not the final checkpoint)
        config.training(store_buffer_in_checkpoints=True, store_envs_in_checkpoints=True)
    if own_ray:
        start_local_ray(1, log=log, log_to_driver=False)
    asked: list[int] = []  # signals received
    if stop_on_signals:
        import signal

        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, lambda num, frame: asked.append(num))
    started = progress["started"] if progress else time.strftime("%Y-%m-%dT%H:%M:%S%z")
    curve: list[dict] = progress["curve"] if progress else []
    resumes: list[dict] = progress["resumes"] if progress else []
    t0 = time.time() - (progress["wall_s"] if progress else 0.0)
    algo = None

    def save_resume_point() -> None:
        nonlocal resume_every_s
        try:
            _save_resume_point(
                algo,
                workdir,
                {
                    "trial": trial.spec(),
                    "experiment": experiment,
                    "git": git,
                    "started": started,
                    "wall_s": round(time.time() - t0, 1),
                    "curve": curve,
                    "resumes": resumes,
                },
            )
        except ValueError as e:  # e.g. an env that does not pickle: go on without resume points
            log(f"{trial.name}: no resume points: {e}")
            resume_every_s = None

    try:
        algo = config.build_algo()
        if progress:
            algo.restore_from_path(str(_resume_dir(workdir) / "checkpoint"))
            resumes.append(
                {
                    "env_steps": curve[-1]["env_steps"] if curve else 0,
                    "wall_s": progress["wall_s"],
                    "at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                }
            )
            log(f"{trial.name}: resumed at {resumes[-1]['env_steps']} env steps ({progress['wall_s']:.0f} s in)")
        saved_at = time.time()
        while True:
            result = algo.train()
            runners = result.get("env_runners", {})
            row = {
                "iteration": int(result["training_iteration"]),
                "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
                "wall_s": round(time.time() - t0, 1),
                "train_return": _number(runners.get("episode_return_mean")),
            }
            # RLlib repeats the last evaluation's results in later iterations: take them when one ran.
            evaluated = (
                result.get("evaluation", {}).get("env_runners")
                if (config.evaluation_interval and row["iteration"] % config.evaluation_interval == 0)
                else None
            )
            if evaluated and "episode_return_mean" in evaluated:
                row["eval_return"] = _number(evaluated["episode_return_mean"])
                row.update({f"eval_{k}": v for k, v in _task_metrics(evaluated).items()})
                log(json.dumps(row))
            curve.append(row)
            if reached(result, experiment["stop"]):
                break
            if asked:
                if resume_every_s is not None:
                    save_resume_point()
                raise TrialStopped(
                    f"{trial.name} stopped at {row['env_steps']} env steps"
                    + (" (resume point saved)" if resume_every_s is not None else "")
                )
            if resume_every_s is not None and time.time() - saved_at >= resume_every_s:
                save_resume_point()
                saved_at = time.time()
        checkpoint = algo.save_to_path(
            str(workdir / "checkpoint"),
            state=algo.get_state(not_components=[COMPONENT_JOINT_REPLAY_BUFFER, COMPONENT_ENV_RUNNER_ENVS]),
        )
    finally:
        if algo is not None:
            algo.stop()
        if own_ray:
            ray.shutdown()
    train_s = time.time() - t0
    final = evaluation.evaluate(checkpoint, episodes=FINAL_EVAL_EPISODES, seed=FINAL_EVAL_SEED)
    return {
        "schema": SCHEMA,
        "trial": trial.spec(),
        "experiment": experiment,
        "seed": trial.seed,
        "env_steps": curve[-1]["env_steps"],
        "final_eval": {
            "episodes": FINAL_EVAL_EPISODES,
            "seed": FINAL_EVAL_SEED,
            **{k: v for k, v in final.items() if k not in ("checkpoint",)},
        },
        "curve": curve,
        "wall_s": round(time.time() - t0, 1),
        "train_wall_s": round(train_s, 1),
        "started": started,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "git": git,
        "machine": machine(),
        "checkpoint": str(checkpoint),
        **({"resumed": resumes} if resumes else {}),
    }


def machine() -> dict:
    """What a result depends on beyond code and seed: the same trial trains bit for bit alike on one
    machine, while on another (measured: docs/results.md) it drifts apart from its first updates on;
    the CPU and the instruction set torch dispatches to decide the updates' rounding."""
    import torch

    model = next(
        (line.split(":", 1)[1].strip() for line in _read_lines("/proc/cpuinfo") if line.startswith("model name")),
        platform.processor(),
    )
    return {
        "host": socket.gethostname(),
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "cpu": model,
        "torch": torch.__version__,
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }


def _read_lines(path: str) -> list[str]:
    try:
        return Path(path).read_text().splitlines()
    except OSError:
        return []


def write_json(path: Path, record: dict) -> Path:
    """Writes a result file atomically (a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(path)
    return path


def write_result(trial: Trial, record: dict, root: Path = ROOT) -> Path:
    """Writes the trial's result file, its paths relative to ``root`` (see :func:`portable_paths`)."""
    return write_json(result_path(trial, root), portable_paths(record, root))


def _relative(path: str | Path | None, root: Path) -> str | None:
    """``path`` relative to ``root``; None for a path outside it (another machine's, e.g. a cluster
    worker's temporary directory)."""
    if path is None:
        return None
    path = Path(path)
    if not path.is_absolute():
        return str(path)
    try:
        return str(path.resolve().relative_to(Path(root).resolve()))
    except ValueError:
        return None


def portable_paths(record: dict, root: Path) -> dict:
    """The record with no absolute path of the machine it ran on: the checkpoint and the modules
    the trial started from (``load_policies``) relative to the checkout's root."""
    out = copy.deepcopy(record)
    if "checkpoint" in out:
        out["checkpoint"] = _relative(out["checkpoint"], root)
    loads = out.get("experiment", {}).get("config", {}).get("load_policies")
    if loads:
        out["experiment"]["config"]["load_policies"] = {pid: _relative(p, root) for pid, p in loads.items()}
    return out


def keep_modules(trial: Trial, checkpoint: str | Path, root: Path = ROOT) -> None:
    """Copies the trial's ``keep_modules`` policies out of its checkpoint into the committed tree
    (other trials start from them, on any machine)."""
    import shutil

    from rllib_damarl.integration.policy_loading import module_dir

    for pid in trial.keep_modules:
        dest = root / kept_module(trial.campaign, trial.name, pid)
        if dest.exists():
            shutil.rmtree(dest)
        shutil.copytree(module_dir(checkpoint, pid), dest)


def trained_from_record(trial: Trial, record: dict, root: Path):
    """A finished trial as :class:`~rllib_damarl.analysis.evaluation.Trained`: its config rebuilt from the
    result file's experiment, its modules from the committed module directories."""
    from ray.rllib.core.rl_module.rl_module import RLModule

    from rllib_damarl.analysis.evaluation import Trained
    from rllib_damarl.tune import experiment_file as ef

    experiment = copy.deepcopy(record["experiment"])
    loads = experiment.get("config", {}).get("load_policies")
    if loads:  # recorded relative to the checkout
        experiment["config"]["load_policies"] = {pid: str(root / p) for pid, p in loads.items()}
    config = ef.build_config(trial.experiment, experiment)
    modules = {
        pid: RLModule.from_checkpoint(str(root / kept_module(trial.campaign, trial.name, pid)))
        for pid in trial.keep_modules
    }
    return Trained(config=config, modules=modules, path=root / kept_module(trial.campaign, trial.name, ""))


def _pack_dirs(dirs: dict[str, Path]) -> bytes:
    """Directories as one tar, each under its name (name -> directory): what travels between the
    driver and a cluster worker, which need not share a disk."""
    import io
    import tarfile

    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        for name, path in dirs.items():
            tar.add(path, arcname=name)
    return buf.getvalue()


def _unpack_dirs(packed: bytes, dest: Path) -> dict[str, Path]:
    """A tar of :func:`_pack_dirs` extracted into ``dest``: name -> its directory there."""
    import io
    import tarfile

    dest.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(packed)) as tar:
        names = sorted({Path(m.name).parts[0] for m in tar.getmembers()})
        tar.extractall(dest, filter="data")
    return {name: dest / name for name in names}


def _unpack_modules(trial: Trial, packed: bytes, root: Path) -> None:
    """The kept modules a cluster worker sent (a tar of ``<policy>/`` directories), committed."""
    import shutil

    tmp = root / kept_module(trial.campaign, trial.name, "_")
    for pid, unpacked in _unpack_dirs(packed, tmp).items():
        dest = root / kept_module(trial.campaign, trial.name, pid)
        if dest.exists():
            shutil.rmtree(dest)
        unpacked.rename(dest)
    tmp.rmdir()


def _loaded_modules(experiment: dict) -> bytes | None:
    """The modules the experiment starts from (``load_policies``), packed for a cluster worker."""
    from rllib_damarl.integration.policy_loading import module_dir

    loads = experiment.get("config", {}).get("load_policies") or {}
    return _pack_dirs({pid: module_dir(path, pid) for pid, path in loads.items()}) if loads else None


def _with_loaded_modules(experiment: dict, packed: bytes | None, dest: Path) -> dict:
    """The experiment as a cluster worker runs it: ``load_policies`` pointing at the modules the
    driver sent, unpacked into ``dest`` (the driver's paths may not exist on this node)."""
    if packed is None:
        return experiment
    out = copy.deepcopy(experiment)
    out["config"]["load_policies"] = {pid: str(path) for pid, path in _unpack_dirs(packed, dest).items()}
    return out


def _next_trial(queue: list[Trial], running: dict, root: Path, log) -> tuple[Trial | None, int]:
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
    return all(result_path(by_name[n], root).exists() for n in trial.needs)


def _running_marker(trial: Trial, root: Path) -> Path:
    return work_dir(trial, root) / "running.json"


def is_running(trial: Trial, root: Path = ROOT) -> bool:
    """Whether a live process on this host holds the trial (a stale marker does not count)."""
    marker = _running_marker(trial, root)
    try:
        info = json.loads(marker.read_text())
    except (OSError, ValueError):
        return False
    if info.get("host") != socket.gethostname():
        return True  # another machine's run (shared storage): trust it
    try:
        os.kill(int(info["pid"]), 0)
    except (OSError, ValueError, KeyError):
        return False
    return True


def _write_marker(trial: Trial, root: Path, pid: int) -> Path:
    marker = _running_marker(trial, root)
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(
        json.dumps({"pid": pid, "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    )
    return marker


def _child_env() -> dict:
    """A trial process's environment: this checkout's ``reproduction`` importable from any root."""
    paths = [str(REPOSITORY), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}


def _trial_main(spec: str, root: str, resume_every_s: float | None = RESUME_EVERY_S) -> int:
    """The process of one local trial: marker, training, result file (then its resume point goes).
    SIGTERM or SIGINT stops it after the iteration in progress, with a resume point."""
    import shutil

    trial, root_path = Trial.from_spec(json.loads(spec)), Path(root)
    marker = _write_marker(trial, root_path, os.getpid())
    try:
        try:
            record = run_trial(
                trial,
                experiment_of(trial, root_path),
                work_dir(trial, root_path),
                resume_every_s=resume_every_s,
                stop_on_signals=True,
            )
        except TrialStopped as e:
            print(e, flush=True)
            return TrialStopped.EXIT_CODE
        keep_modules(trial, record["checkpoint"], root_path)
        print(f"written: {write_result(trial, record, root_path)}", flush=True)
        shutil.rmtree(_resume_dir(work_dir(trial, root_path)), ignore_errors=True)
    finally:
        marker.unlink(missing_ok=True)
    return 0


def pending(campaign: str, root: Path = ROOT, only: str | None = None) -> list[Trial]:
    import fnmatch

    out = [t for t in trials(campaign) if not result_path(t, root).exists()]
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
    (by :func:`time_left_s`), and when they have passed, stop the running trials with their resume
    points (the next run continues them).
    """
    if resume_every_s is not None and resume_every_s < 0:
        raise ValueError(f"resume_every_s must be >= 0 or None, got {resume_every_s}")
    if time_limit_s is not None and (time_limit_s <= 0 or address):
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
    if campaign == "table2":  # the cross-play of every delay whose trials have all finished
        from reproduction.crossplay import run_crossplay

        run_crossplay(root, log)
    if campaign == "delay-models":  # every finished run under the test delays
        from reproduction.delay_tests import run_delay_tests

        run_delay_tests(root, log)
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


def _terminate(signum, frame):
    raise SystemExit(128 + signum)  # so that the run's ``finally`` ends the trials it started


def _run_local(
    todo: list[Trial],
    jobs: int,
    root: Path,
    log,
    resume_every_s: float | None = RESUME_EVERY_S,
    deadline: float | None = None,
) -> int:
    import signal

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    running: dict[str, tuple[Trial, subprocess.Popen, Any]] = {}
    failed = 0
    queue = list(todo)
    stopping = False
    try:
        while queue or running:
            if deadline is not None and _clock() >= deadline and not stopping:
                stopping = True
                queue.clear()
                if running:
                    log(f"time limit: stopping {', '.join(running)} after their iterations in progress")
                for _, proc, _ in running.values():
                    proc.terminate()  # the trial saves a resume point and exits
            while len(running) < jobs:
                trial, skipped = _next_trial(queue, running, root, log)
                failed += skipped
                if trial is None:
                    break
                if result_path(trial, root).exists() or is_running(trial, root):
                    continue  # another `run` of this campaign took it meanwhile
                if deadline is not None:
                    expected = time_left_s(
                        trial, _finished_wall_times(trial.campaign, root), resume_progress(trial, root)
                    )
                    if expected is not None and _clock() + expected > deadline:
                        log(
                            f"not starting {trial.name}: it needs about {expected / 60:.0f} min, "
                            f"{max(deadline - _clock(), 0) / 60:.0f} min are left"
                        )
                        continue
                wd = work_dir(trial, root)
                wd.mkdir(parents=True, exist_ok=True)
                logfile = open(wd / "log.txt", "a")  # a resumed trial's log goes on
                proc = subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "reproduction.runner",
                        "--trial",
                        json.dumps(trial.spec()),
                        "--root",
                        str(root),
                        "--resume-every",
                        str(-1 if resume_every_s is None else resume_every_s),
                    ],
                    stdout=logfile,
                    stderr=subprocess.STDOUT,
                    cwd=root,
                    env=_child_env(),
                )
                _write_marker(trial, root, proc.pid)
                running[trial.name] = (trial, proc, logfile)
                log(f"started {trial.name} (pid {proc.pid}, log {wd / 'log.txt'})")
            time.sleep(2)
            for name, (trial, proc, logfile) in list(running.items()):
                if proc.poll() is None:
                    continue
                logfile.close()
                del running[name]
                if proc.returncode == 0 and result_path(trial, root).exists():
                    record = json.loads(result_path(trial, root).read_text())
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
            _running_marker(trial, root).unlink(missing_ok=True)
    return failed


def _run_on_cluster(todo: list[Trial], jobs: int, address: str, root: Path, log) -> int:
    import ray

    owns = not ray.is_initialized()
    if owns:
        ray.init(address=address)

    @ray.remote(num_cpus=1)
    def remote_trial(spec: dict, experiment: dict, loaded: bytes | None) -> dict:
        import tempfile

        from rllib_damarl.integration.policy_loading import module_dir

        trial = Trial.from_spec(spec)
        workdir = Path(tempfile.mkdtemp(prefix=f"damarl-{trial.name}-"))
        record = run_trial(
            trial,
            _with_loaded_modules(experiment, loaded, workdir / "loaded"),
            workdir,
            own_ray=False,
            resume_every_s=None,
        )  # a fresh temporary directory: nothing to resume
        # The checkpoint is on the worker's disk: send the kept modules' files.
        record["modules_dir"] = (
            _pack_dirs({pid: module_dir(record["checkpoint"], pid) for pid in trial.keep_modules})
            if trial.keep_modules
            else None
        )
        return record

    failed, git = 0, git_state(root)
    queue, running = list(todo), {}
    try:
        while queue or running:
            while len(running) < jobs:
                trial, skipped = _next_trial(queue, running, root, log)
                failed += skipped
                if trial is None:
                    break
                if result_path(trial, root).exists() or is_running(trial, root):
                    continue  # another `run` of this campaign took it meanwhile
                experiment = experiment_of(trial, root)
                _write_marker(trial, root, os.getpid())  # this driver holds it while its task runs
                running[remote_trial.remote(trial.spec(), experiment, _loaded_modules(experiment))] = trial, experiment
                log(f"submitted {trial.name}")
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
                _running_marker(trial, root).unlink(missing_ok=True)
                continue
            record["git"] = git  # the driver's checkout, which defined the trial
            record["experiment"] = experiment  # as the driver defined it (the worker's paths are gone)
            packed = record.pop("modules_dir")
            if packed:
                _unpack_modules(trial, packed, root)
            write_result(trial, record, root)
            _running_marker(trial, root).unlink(missing_ok=True)
            log(f"finished {trial.name} in {record['wall_s']:.0f} s")
    finally:
        for trial, _ in running.values():  # interrupted: Ray ends the tasks of a driver that goes
            _running_marker(trial, root).unlink(missing_ok=True)
        if owns:
            ray.shutdown()
    return failed


def resume_progress(trial: Trial, root: Path = ROOT) -> dict | None:
    """The progress record of the trial's resume point (env steps and wall time so far), if it has one."""
    try:
        return json.loads((_resume_dir(work_dir(trial, root)) / "progress.json").read_text())
    except (OSError, ValueError):
        return None


def _finished_wall_times(campaign: str, root: Path) -> dict[str, list[float]]:
    """experiment -> the wall times of its finished trials."""
    out: dict[str, list[float]] = {}
    for t in trials(campaign):
        if result_path(t, root).exists():
            out.setdefault(t.experiment, []).append(json.loads(result_path(t, root).read_text())["wall_s"])
    return out


def time_left_s(trial: Trial, walls: dict[str, list[float]], progress: dict | None) -> float | None:
    """The wall time an unfinished trial will take: the mean of the finished trials of its
    experiment (else of all), less what its resume point has done; None before the first."""
    every = [w for ws in walls.values() for w in ws]
    if not every:
        return None
    ws = walls.get(trial.experiment) or every
    return max(sum(ws) / len(ws) - (float(progress["wall_s"]) if progress else 0.0), 0.0)


def status(campaign: str, root: Path = ROOT) -> dict:
    """Per cell: finished, running and pending trials (``resumable``: pending ones with a resume
    point); overall counts and wall time, and the wall time the unfinished trials will take
    (``remaining_trial_s``, by :func:`time_left_s`; None before the first finished trial)."""
    cells: dict[str, dict] = {}
    walls = _finished_wall_times(campaign, root)
    left: list[float | None] = []
    for t in trials(campaign):
        cell = cells.setdefault(
            " / ".join(f"{k}={v}" for k, v in t.labels.items()),
            {"finished": 0, "running": 0, "pending": 0, "resumable": 0},
        )
        if result_path(t, root).exists():
            cell["finished"] += 1
            continue
        progress = resume_progress(t, root)
        if is_running(t, root):
            cell["running"] += 1
        else:
            cell["pending"] += 1
            cell["resumable"] += progress is not None
        left.append(time_left_s(t, walls, progress))
    total = {k: sum(c[k] for c in cells.values()) for k in ("finished", "running", "pending", "resumable")}
    every = [w for ws in walls.values() for w in ws]
    mean = sum(every) / len(every) if every else None
    return {
        "campaign": campaign,
        "cells": cells,
        **total,
        "mean_trial_wall_s": round(mean, 1) if mean is not None else None,
        "remaining_trial_s": round(sum(left), 1) if mean is not None else None,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="one campaign trial (internal: started by `python -m reproduction run`)")
    p.add_argument("--trial", required=True)
    p.add_argument("--root", required=True)
    p.add_argument("--resume-every", type=float, default=RESUME_EVERY_S, help="seconds (negative: no resume points)")
    args = p.parse_args(argv)
    return _trial_main(args.trial, args.root, None if args.resume_every < 0 else args.resume_every)


if __name__ == "__main__":
    sys.exit(main())
