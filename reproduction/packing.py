"""Policy modules as tar bytes, for the Ray cluster scheduler: the driver and a worker need not share a
disk, so the modules a trial starts from (``load_policies``) travel to the worker and the modules it
keeps travel back."""

from __future__ import annotations

import copy
import io
import tarfile
import tempfile
from pathlib import Path, PurePosixPath

from reproduction.records import commit_dir
from reproduction.trials import Trial, kept_module
from rllib_damarl.integration.policy_loading import module_dir


def pack_dirs(dirs: dict[str, Path]) -> bytes:
    """Directories as one tar, each under its name (name -> directory)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        for name, path in dirs.items():
            tar.add(path, arcname=name)
    return buf.getvalue()


def packed_names(tar: tarfile.TarFile) -> list[str]:
    """The directories a tar of :func:`pack_dirs` holds, every member checked before anything is
    extracted: a relative name without ``..`` inside one of those directories, and a plain file or
    directory (no links, devices or the like).

    Raises:
        ValueError: naming the first member that is not so.
    """
    names = set()
    for member in tar.getmembers():
        parts = PurePosixPath(member.name).parts
        if not parts or parts[0] == "/" or ".." in parts or "\\" in member.name:
            raise ValueError(f"packed modules: the member {member.name!r} is not a path inside a module directory")
        if not (member.isdir() or (member.isfile() and len(parts) > 1)):
            raise ValueError(f"packed modules: the member {member.name!r} is not a file in a module directory")
        names.add(parts[0])
    return sorted(names)


def unpack_dirs(packed: bytes, dest: Path) -> dict[str, Path]:
    """A tar of :func:`pack_dirs` extracted into ``dest``: name -> its directory there. Nothing is
    extracted from a tar with a member :func:`packed_names` refuses."""
    with tarfile.open(fileobj=io.BytesIO(packed)) as tar:
        names = packed_names(tar)
        dest.mkdir(parents=True, exist_ok=True)
        tar.extractall(dest, filter="data")
    return {name: dest / name for name in names}


def pack_kept_modules(trial: Trial, checkpoint: str | Path) -> bytes | None:
    """The trial's ``keep_modules`` out of its checkpoint on a worker's disk, packed for the driver."""
    if not trial.keep_modules:
        return None
    return pack_dirs({pid: module_dir(checkpoint, pid) for pid in trial.keep_modules})


def unpack_modules(trial: Trial, packed: bytes, root: Path) -> None:
    """The kept modules a cluster worker sent (a tar of ``<policy>/`` directories), committed: each
    extracted into a fresh temporary directory beside them first, then put in place of the one it
    replaces (:func:`~reproduction.records.commit_dir`). A tar with a bad member changes nothing."""
    parent = root / kept_module(trial.campaign, trial.name, "")
    parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=parent, prefix=".unpacking-") as tmp:
        for pid, unpacked in unpack_dirs(packed, Path(tmp)).items():
            commit_dir(unpacked, root / kept_module(trial.campaign, trial.name, pid))


def loaded_modules(experiment: dict) -> bytes | None:
    """The modules the experiment starts from (``load_policies``), packed for a cluster worker."""
    loads = experiment.get("config", {}).get("load_policies") or {}
    return pack_dirs({pid: module_dir(path, pid) for pid, path in loads.items()}) if loads else None


def with_loaded_modules(experiment: dict, packed: bytes | None, dest: Path) -> dict:
    """The experiment as a cluster worker runs it: ``load_policies`` pointing at the modules the
    driver sent, unpacked into ``dest`` (the driver's paths may not exist on this node)."""
    if packed is None:
        return experiment
    out = copy.deepcopy(experiment)
    out["config"]["load_policies"] = {pid: str(path) for pid, path in unpack_dirs(packed, dest).items()}
    return out
