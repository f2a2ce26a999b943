"""Running markers: the file in a trial's work directory that says which process on which host holds the
trial, so that two runs of a campaign never train it twice (a marker whose process is gone does not count).
:func:`claim` checks and marks under a lock (``fcntl.flock``), so two runs racing for one trial on a host
cannot both take it; markers are written atomically (a temporary file renamed into place)."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

from reproduction.records import ROOT, is_finished, work_dir
from reproduction.trials import Trial


def running_marker(trial: Trial, root: Path) -> Path:
    return work_dir(trial, root) / "running.json"


def is_running(trial: Trial, root: Path = ROOT) -> bool:
    """Whether a live process on this host holds the trial (a stale marker does not count)."""
    marker = running_marker(trial, root)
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


def write_marker(trial: Trial, root: Path, pid: int) -> Path:
    """Marks the trial as held by ``pid`` (atomically: a reader never sees half a marker)."""
    marker = running_marker(trial, root)
    marker.parent.mkdir(parents=True, exist_ok=True)
    tmp = marker.with_name(f".{marker.name}.{os.getpid()}.tmp")
    tmp.write_text(
        json.dumps({"pid": pid, "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    )
    tmp.replace(marker)
    return marker


@contextlib.contextmanager
def _claim_lock(trial: Trial, root: Path) -> Iterator[None]:
    lock = running_marker(trial, root).with_name("claim.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def claim(trial: Trial, root: Path, pid: int) -> Path | None:
    """Marks the trial as held by ``pid`` unless a live process holds it already or it has finished
    meanwhile (checked and marked under one lock: a trial's process writes its result before it
    drops its marker); the marker, or None when the trial is taken or done."""
    with _claim_lock(trial, root):
        if is_running(trial, root) or is_finished(trial, root):
            return None
        return write_marker(trial, root, pid)
