"""Starting policies from another run's checkpoint (e.g. the paper's Fig. 4c: predators trained
against a fixed prey).

``LoadPolicies({"prey": CHECKPOINT})`` is an ``on_algorithm_init`` callback: when the algorithm is
built it restores each named policy's RLModule (weights and, for DAMA-DDPG, its critic and target
networks) from the checkpoint's policy of the same name, then sends the weights to the env
runners. Together with ``policies_to_train`` (RLlib's switch; the learner never updates the other
policies) this freezes a policy at a trained one::

    config.multi_agent(policies_to_train=["predator"])
    config.callbacks(on_algorithm_init=LoadPolicies({"prey": "results/prey_run/checkpoint"}))

In a tuned-example YAML: ``policies_to_train: [predator]`` and ``load_policies: {prey: PATH}``.
``CHECKPOINT`` is an algorithm checkpoint, a directory below which the newest one is taken, or a
saved RLModule directory of that policy (``.../learner_group/learner/rl_module/prey``).
"""

from __future__ import annotations

import json
import pickletools
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path

from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE

MODULES = Path(COMPONENT_LEARNER_GROUP) / COMPONENT_LEARNER / COMPONENT_RL_MODULE
CHECKPOINT_FILES = ("rllib_checkpoint.json", "class_and_ctor_args.pkl")  # what every algorithm checkpoint holds
TUNE = "checkpoint_"  # how Tune names a trial's checkpoints (checkpoint_000003)


class CheckpointError(ValueError):
    """A path that is not a usable checkpoint."""


def damaged_file(files: Iterable[Path]) -> tuple[Path, str] | None:
    """The first of ``files`` (``.pkl`` and ``.json``; others are not looked at) that is not whole,
    with what is wrong: a pickle is read opcode by opcode up to its end (nothing is unpickled, so
    nothing runs), a JSON file parsed. None if every one is whole."""
    for file in files:
        try:
            if file.suffix == ".pkl":
                with open(file, "rb") as f:
                    for _ in pickletools.genops(f):
                        pass
            elif file.suffix == ".json":
                json.loads(file.read_bytes().decode("utf-8"))
        except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError is a ValueError
            return file, f"truncated or damaged ({(str(e).splitlines() or [''])[0]})"
        except OSError as e:
            return file, f"unreadable ({e.strerror or e})"
    return None


def checkpoint_problem(checkpoint: Path, everything: bool = False) -> str | None:
    """What makes ``checkpoint`` (an algorithm checkpoint directory) unusable: a file every
    checkpoint has that is missing (a save cut short, e.g. by a full disk), or a truncated or damaged
    file among those that loading its policies reads (``everything``: among all its files, as
    restoring the whole algorithm reads them). None for a usable one."""
    missing = [name for name in CHECKPOINT_FILES if not (checkpoint / name).is_file()]
    if not (checkpoint / MODULES).is_dir():
        missing.append(str(MODULES))
    if missing:
        return f"is incomplete (no {', '.join(missing)})"
    files = checkpoint.rglob("*") if everything else (checkpoint / MODULES).rglob("*")
    bad = damaged_file(sorted({checkpoint / CHECKPOINT_FILES[1], *(f for f in files if f.is_file())}))
    return None if bad is None else f"has a file that is {bad[1]}: {bad[0]}"


def find_checkpoint(path: str | Path) -> Path:
    """``path`` itself if it is an algorithm checkpoint, else the newest usable one below it
    (absolute). Below a directory, newer checkpoints that are not usable (:func:`checkpoint_problem`)
    are passed over with a warning naming each, and where the checkpoints belong to several trials (or
    experiments) a warning says which one was taken.

    Raises:
        CheckpointError: for no checkpoint there, or ``path`` itself an unusable one.
    """
    path = Path(path).resolve()
    if (path / "rllib_checkpoint.json").is_file():
        problem = checkpoint_problem(path)
        if problem is not None:
            raise CheckpointError(f"checkpoint {path} {problem}")
        return path
    found = sorted(path.glob("**/rllib_checkpoint.json"), key=lambda p: p.stat().st_mtime) if path.is_dir() else []
    found = [p.parent for p in found if (p.parent / COMPONENT_LEARNER_GROUP).is_dir() or p.parent.name.startswith(TUNE)]
    for candidate in reversed(found):
        problem = checkpoint_problem(candidate)
        if problem is None:
            trials = sorted({str(c.parent.relative_to(path)) for c in found})
            if len(trials) > 1:
                warnings.warn(
                    f"{path} holds the checkpoints of {len(trials)} trials ({', '.join(trials[:3])}"
                    f"{', ...' if len(trials) > 3 else ''}); taking the "
                    f"newest usable one, {candidate.relative_to(path)} (give a trial's directory to choose)",
                    stacklevel=2,
                )
            return candidate
        warnings.warn(f"passed over checkpoint {candidate}: it {problem}", stacklevel=2)
    raise CheckpointError(f"no algorithm checkpoint at {path}" + (" (none below it is usable)" if found else ""))


def module_dir(checkpoint: str | Path, policy: str) -> Path:
    """The saved RLModule of ``policy`` in ``checkpoint`` (see the module docstring), its files
    checked to be whole (:func:`damaged_file`)."""
    path = Path(checkpoint).expanduser().resolve()
    if (path / "module_state.pkl").is_file() and path.name == policy:
        bad = damaged_file(sorted(f for f in path.rglob("*") if f.is_file()))
        if bad is not None:
            raise CheckpointError(f"load_policies: the module {path} has a file that is {bad[1]}: {bad[0]}")
        return path
    if not path.exists():
        raise FileNotFoundError(f"load_policies: no such checkpoint {path}")
    modules = find_checkpoint(path) / MODULES
    if not (modules / policy).is_dir():
        have = sorted(p.name for p in modules.iterdir() if p.is_dir()) if modules.is_dir() else []
        raise ValueError(f"load_policies: checkpoint {path} has no policy {policy!r}; it has {have}")
    return modules / policy


class LoadPolicies:
    """``on_algorithm_init`` callback restoring policies from checkpoints (module docstring)."""

    def __init__(self, checkpoints: Mapping[str, str | Path]):
        if not isinstance(checkpoints, Mapping) or not checkpoints:
            raise ValueError(f"load_policies must map policy ids to checkpoints, got {checkpoints!r}")
        self.checkpoints = {str(pid): str(path) for pid, path in checkpoints.items()}
        for pid, path in self.checkpoints.items():
            module_dir(path, pid)  # fail at config time, not after the algorithm is built

    def __call__(self, *, algorithm, **kwargs) -> None:
        unknown = set(self.checkpoints) - set(algorithm.config.policies)
        if unknown:
            raise ValueError(
                f"load_policies names unknown policies {sorted(unknown)}; policies: {sorted(algorithm.config.policies)}"
            )
        for pid, path in self.checkpoints.items():
            algorithm.restore_from_path(module_dir(path, pid), component=str(MODULES / pid))
        for group in (algorithm.env_runner_group, getattr(algorithm, "eval_env_runner_group", None)):
            if group is not None:
                group.sync_weights(from_worker_or_learner_group=algorithm.learner_group, inference_only=True)

    def __repr__(self) -> str:
        return f"LoadPolicies({self.checkpoints!r})"
