"""What a campaign's trials leave in the checkout and how it is written: the result files (atomic, with
paths relative to the checkout and the code and machine they ran on), the kept modules, and a finished
trial rebuilt from them; also where a trial's experiment comes from and where it works."""

from __future__ import annotations

import copy
import json
import os
import platform
import shutil
import socket
import subprocess
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
from ray.rllib.core.rl_module.rl_module import RLModule

from reproduction.trials import Trial, kept_module
from rllib_damarl.analysis.evaluation import Trained
from rllib_damarl.integration.policy_loading import module_dir
from rllib_damarl.tune import experiment_file as ef

SCHEMA = 1
REPOSITORY = Path(__file__).resolve().parents[1]  # the checkout this code is in
ROOT = REPOSITORY  # where campaigns read tuned examples and write results (tests pass another)


def results_dir(campaign: str, root: Path = ROOT) -> Path:
    """The campaign's committed result files: one per finished trial, and what is played from them."""
    return root / "docs" / "data" / "reproduction" / campaign


def result_path(trial: Trial, root: Path = ROOT) -> Path:
    return results_dir(trial.campaign, root) / f"{trial.name}.json"


def work_dir(trial: Trial, root: Path = ROOT) -> Path:
    """The trial's checkpoints, log, resume point and running marker (not committed)."""
    return root / "results" / "campaign" / trial.campaign / trial.name


def experiment_of(trial: Trial, root: Path = ROOT) -> dict:
    """The trial's experiment: the tuned example's, with the trial's overrides set."""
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


def git_state(root: Path = ROOT) -> dict:
    def git(*args) -> str:
        try:
            return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return ""

    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "rllib_damarl")
    return {"commit": git("rev-parse", "HEAD") or None, "dirty": bool(dirty)}


def machine() -> dict:
    """What a result depends on beyond code and seed: the same trial trains bit for bit alike on one
    machine, while on another (measured: docs/results.md) it drifts apart from its first updates on;
    the CPU and the instruction set torch dispatches to decide the updates' rounding."""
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
    """Writes a result file atomically (a reader never sees half a file): into a temporary file of
    this writer's own in the same directory, flushed to disk, then renamed into place, so two
    writers of one file leave one whole file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0o600 would keep the file from other readers
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(record, indent=1) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_json(path: Path) -> dict | None:
    """The JSON object in ``path``; None, with a warning naming the file, for a torn or unreadable
    one (a write cut short, a disk that filled up): its trial is then not finished, and runs again."""
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        warnings.warn(
            f"{path}: a torn or unreadable result file ({type(e).__name__}: {e}); treated as missing", stacklevel=2
        )
        return None
    if not isinstance(data, dict):
        warnings.warn(f"{path}: not a result record (a JSON {type(data).__name__}); treated as missing", stacklevel=2)
        return None
    return data


def read_result(trial: Trial, root: Path = ROOT) -> dict | None:
    """The trial's result record, or None while it is not finished (no file, or a torn one)."""
    return read_json(result_path(trial, root))


def is_finished(trial: Trial, root: Path = ROOT) -> bool:
    return read_result(trial, root) is not None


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


def commit_dir(new: Path, dest: Path) -> None:
    """Puts the directory ``new`` at ``dest`` (on the same file system), in place of what ``dest``
    held: the old directory is moved aside, not deleted, until the new one is in place, and moved
    back if that fails."""
    if not dest.exists():
        new.rename(dest)
        return
    old = dest.with_name(f".{dest.name}.old-{os.getpid()}")
    dest.rename(old)
    try:
        new.rename(dest)
    except OSError:
        old.rename(dest)
        raise
    shutil.rmtree(old)


def keep_modules(trial: Trial, checkpoint: str | Path, root: Path = ROOT) -> None:
    """Copies the trial's ``keep_modules`` policies out of its checkpoint into the committed tree
    (other trials start from them, on any machine): each copied beside its place first, then put
    there (:func:`commit_dir`)."""
    for pid in trial.keep_modules:
        dest = root / kept_module(trial.campaign, trial.name, pid)
        dest.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=dest.parent, prefix=".copying-") as tmp:
            shutil.copytree(module_dir(checkpoint, pid), Path(tmp) / pid)
            commit_dir(Path(tmp) / pid, dest)


def trained_from_record(trial: Trial, record: dict, root: Path) -> Trained:
    """A finished trial as :class:`~rllib_damarl.analysis.evaluation.Trained`: its config rebuilt from the
    result file's experiment, its modules from the committed module directories."""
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


def play_finished(
    out: Path,
    trials: list[Trial],
    play: Callable[[list[Trial], list[Trained]], dict],
    root: Path,
    log: Callable[[str], None],
) -> Path:
    """Plays finished trials from their result files and committed modules (so on any machine):
    ``play(trials, their runs)`` gives the record that ``out`` gets, with its wall time and code."""
    torch.set_num_threads(1)
    t0 = time.time()
    runs = [trained_from_record(t, read_result(t, root), root) for t in trials]
    record = {**play(trials, runs), "wall_s": round(time.time() - t0, 1), "git": git_state(root)}
    write_json(out, record)
    log(f"written: {out}")
    return out
