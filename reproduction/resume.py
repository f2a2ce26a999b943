"""Resume points: a local trial's whole learning and sampling state with its progress so far, saved
in its work directory so that a stopped trial continues bit for bit; saved beside the last one and
swapped in, and continued only by the same code and trial definition, in a process with the same
``PYTHONHASHSEED`` (RLlib's multi-agent PPO samples in an order that follows string hashing)."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

from ray.rllib.algorithms.algorithm import Algorithm

from reproduction.records import ROOT, work_dir, write_json
from reproduction.trials import Trial


def hash_seed() -> str | None:
    """This process's PYTHONHASHSEED (None: random), which a resume point records."""
    return os.environ.get("PYTHONHASHSEED")


def resume_dir(workdir: Path) -> Path:
    return workdir / "resume"


def resume_point(trial: Trial, experiment: dict, workdir: Path, git: dict, log: Callable[[str], None]) -> dict | None:
    """The trial's last resume point (its progress record), if one exists that this code can
    continue; a stale one (another commit or trial definition) is deleted."""
    point, old = resume_dir(workdir), workdir / "resume.old"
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
        else f"it was saved with PYTHONHASHSEED={progress.get('hash_seed')}, this process has {hash_seed()}"
        if progress.get("hash_seed") != hash_seed()
        else None
    )
    if why is not None:
        log(f"{trial.name}: not resuming from {point} ({why}): training from scratch")
        shutil.rmtree(point)
        return None
    return progress


def save_resume_point(algo: Algorithm, workdir: Path, progress: dict) -> None:
    """Writes the resume point next to the last one, then swaps them (a stop at any moment leaves
    one whole resume point)."""
    point, tmp, old = resume_dir(workdir), workdir / "resume.tmp", workdir / "resume.old"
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


def resume_progress(trial: Trial, root: Path = ROOT) -> dict | None:
    """The progress record of the trial's resume point (env steps and wall time so far), if it has one."""
    try:
        return json.loads((resume_dir(work_dir(trial, root)) / "progress.json").read_text())
    except (OSError, ValueError):
        return None
