"""Running markers: the file in a trial's work directory that says which process on which host holds the
trial, so that two runs of a campaign never train it twice (a marker whose process is gone does not count)."""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from reproduction.records import ROOT, work_dir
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
    marker = running_marker(trial, root)
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(
        json.dumps({"pid": pid, "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    )
    return marker
