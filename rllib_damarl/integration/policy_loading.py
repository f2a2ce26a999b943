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

from collections.abc import Mapping
from pathlib import Path

from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE

MODULES = Path(COMPONENT_LEARNER_GROUP) / COMPONENT_LEARNER / COMPONENT_RL_MODULE


class CheckpointError(ValueError):
    """A path that is not a usable checkpoint."""


def find_checkpoint(path: str | Path) -> Path:
    """``path`` itself if it is an algorithm checkpoint, else the newest one below it (absolute)."""
    path = Path(path).resolve()
    if (path / "rllib_checkpoint.json").is_file() and (path / "learner_group").is_dir():
        return path
    found = sorted(path.glob("**/rllib_checkpoint.json"), key=lambda p: p.stat().st_mtime) if path.is_dir() else []
    found = [p.parent for p in found if (p.parent / "learner_group").is_dir()]
    if not found:
        raise CheckpointError(f"no algorithm checkpoint at {path}")
    return found[-1]


def module_dir(checkpoint: str | Path, policy: str) -> Path:
    """The saved RLModule of ``policy`` in ``checkpoint`` (see the module docstring)."""
    path = Path(checkpoint).expanduser().resolve()
    if (path / "module_state.pkl").is_file() and path.name == policy:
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
