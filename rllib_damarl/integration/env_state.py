"""Envs as they stand, pickled: the state a checkpoint needs to continue an episode exactly.

Plain ``pickle`` is not enough for many envs: gymnasium's :class:`~gymnasium.utils.EzPickle` (which
mpe2's and many other envs inherit) pickles an env as its constructor arguments, so an unpickled
env is a *new* one (a fresh world, fresh random generators), not the one that was saved.
:func:`dumps` pickles every ``EzPickle`` object by its attributes instead, as any other object;
:func:`loads` is ``pickle.loads``. Render resources pickle as new ones: a pygame ``Surface`` as a
blank surface of its size (a render buffer: the next render draws it again), a pygame ``freetype``
font as the same font file at the same size (as None once freetype was quit: it was unusable). An env that holds
what cannot be pickled (a
simulator's C handle, a window, a socket) raises the pickling error.

Checkpoints that continue sampling bit for bit keep each env runner's sampling state (its sub-envs
mid-episode and what its sampling loop holds of them; DAMA-PPO's also its process's global random
generators) under
:data:`COMPONENT_ENV_RUNNER_ENVS`, one entry per env runner index, and the evaluation env runners'
under :data:`COMPONENT_EVAL_ENV_RUNNER_ENVS` (:func:`sampling_states`, :func:`set_sampling_states`);
each algorithm's env runner says what its state holds.
"""

from __future__ import annotations

import copyreg
import io
import logging
import pickle
import random
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from gymnasium.utils import EzPickle

logger = logging.getLogger(__name__)

COMPONENT_ENV_RUNNER_ENVS = "env_runner_envs"  # the algorithm state's key: env runner index -> sampling state
COMPONENT_EVAL_ENV_RUNNER_ENVS = "eval_env_runner_envs"  # the same for the evaluation env runners


def _with_attributes(obj: Any, state: dict) -> None:
    obj.__dict__.update(state)


def _blank_surface(size: tuple[int, int]):
    import pygame

    return pygame.Surface(size)


def _font(path: str, size: float):
    import pygame.freetype

    pygame.freetype.init()
    return pygame.freetype.Font(path, size)


class _AsTheyStand(pickle.Pickler):
    def reducer_override(self, obj):
        if isinstance(obj, type):
            return NotImplemented
        if isinstance(obj, EzPickle):
            # (reconstruct without __init__, no args, state, -, -, how to set the state)
            return copyreg.__newobj__, (type(obj),), dict(obj.__dict__), None, None, _with_attributes
        pygame = sys.modules.get("pygame")
        if pygame is not None:
            if isinstance(obj, pygame.Surface):
                return _blank_surface, (obj.get_size(),)
            freetype = sys.modules.get("pygame.freetype")
            if freetype is not None and isinstance(obj, freetype.Font):
                try:
                    return _font, (obj.path, obj.size)
                except pygame.error:  # freetype was quit since (another env's close): unusable already
                    return type(None), ()
        return NotImplemented


def dumps(obj: Any) -> bytes:
    """``obj`` pickled with every ``EzPickle`` object in it by its attributes (see the module docstring)."""
    buf = io.BytesIO()
    _AsTheyStand(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return buf.getvalue()


def loads(data: bytes) -> Any:
    return pickle.loads(data)


def unpicklable_env_error(env: Any, error: Exception, option: str = "store_envs_in_checkpoints") -> ValueError:
    """The error for a sub-env that cannot be pickled: it names the wrappers down to the user's env
    and the option that turns saving the envs off."""
    chain = []
    while env is not None and len(chain) < 10:
        chain.append(type(env).__name__)
        env = getattr(env, "env", None)
    return ValueError(
        f"{option}: the sub-env ({' > '.join(chain)}) cannot be pickled ({type(error).__name__}: {error}); "
        f"turn training({option}=False) for this env"
    )


def process_rng_state() -> dict:
    """This process's global random generators as they stand: Python's, NumPy's, torch's CPU one and,
    once CUDA is initialized in the process, torch's CUDA ones (one per device)."""
    state = {"random": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_initialized():
        state["torch_cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_process_rng_state(state: dict) -> None:
    """Sets this process's global random generators to a :func:`process_rng_state`'s. Saved CUDA
    generators are set where this process has as many CUDA devices; otherwise (a CPU-only restore,
    another device count) torch's CUDA generators keep their seeds, with a warning."""
    random.setstate(state["random"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    cuda = state.get("torch_cuda")
    if cuda is not None:
        if torch.cuda.is_available() and torch.cuda.device_count() == len(cuda):
            torch.cuda.set_rng_state_all(cuda)
        else:
            logger.warning(
                f"the saved random state has {len(cuda)} CUDA generator(s), this process "
                f"{torch.cuda.device_count() if torch.cuda.is_available() else 0} CUDA device(s): "
                "torch's CUDA generators are not restored"
            )


def _runner_sampling_state(runner) -> tuple[int, bytes | None]:
    get = getattr(runner, "get_sampling_state", None)  # None: an evaluation runner class without one
    return runner.worker_index, None if get is None else get()


def _set_runner_sampling_state(runner, index: int, state: bytes | None) -> bool:
    if runner.env is None or not hasattr(runner, "set_sampling_state"):  # nothing it could have saved
        return True
    if state is None or runner.worker_index != index:
        return False
    runner.set_sampling_state(state)
    return True


def runner_groups(algo, training: str, evaluation: str) -> dict[str, tuple[Any, str]]:
    """State key -> (env runner group, its name in messages): the algorithm's training runners under
    ``training`` and, where it has them, its evaluation runners under ``evaluation``."""
    groups = {training: (algo.env_runner_group, "env runners")}
    if algo.eval_env_runner_group is not None:
        groups[evaluation] = (algo.eval_env_runner_group, "evaluation env runners")
    return groups


def _groups(algo) -> dict[str, tuple[Any, str]]:
    return runner_groups(algo, COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS)


def sampling_states(algo, wanted: Callable[[str], bool]) -> dict:
    """The algorithm's env runners' sampling states for a checkpoint: under
    :data:`COMPONENT_ENV_RUNNER_ENVS` (training) and :data:`COMPONENT_EVAL_ENV_RUNNER_ENVS`
    (evaluation, where the algorithm has evaluation runners) each runner's ``get_sampling_state()``
    by runner index (runners without envs left out), for each of the two components ``wanted``.

    The evaluation runners' matter for evaluations by timesteps: RLlib reseeds the eval envs only for
    evaluations by episodes, so by timesteps an evaluation starts from the envs' random generators
    as the last one left them (and, on a local evaluation runner, from their episodes in progress)."""
    out = {}
    for key, (group, _) in _groups(algo).items():
        if wanted(key):
            saved = group.foreach_env_runner(_runner_sampling_state)
            out[key] = {i: s for i, s in saved if s is not None}
    return out


def set_sampling_states(algo, state: dict, algorithm: str) -> None:
    """Gives every env runner its saved sampling state (from :func:`sampling_states`), each remote
    runner only its own; warns, naming ``algorithm``, if some runner with envs has none saved or is
    unhealthy (it starts new episodes), and if the checkpoint holds the evaluation runners' states but the algorithm
    has no evaluation runners (they are dropped)."""
    groups = _groups(algo)
    if COMPONENT_EVAL_ENV_RUNNER_ENVS in state and COMPONENT_EVAL_ENV_RUNNER_ENVS not in groups:
        logger.warning(
            f"{algorithm} restored without evaluation env runners from a checkpoint that saved theirs: "
            "their sampling states are not used"
        )
    for key, (group, which) in groups.items():
        if key not in state:
            continue
        states, found = state[key], []
        local = group.local_env_runner
        if local is not None:
            found.append(_set_runner_sampling_state(local, local.worker_index, states.get(local.worker_index)))
        remote = group.healthy_env_runner_ids()
        if len(remote) < group.num_remote_env_runners():  # an unhealthy runner gets none: it starts anew
            found.append(False)
        if remote:  # a list of functions: RLlib 2.61 takes per-runner kwargs only with one (or a method name)
            found += group.foreach_env_runner(
                [_set_runner_sampling_state] * len(remote),
                kwargs=[{"index": i, "state": states.get(i)} for i in remote],
                local_env_runner=False,
                remote_worker_ids=remote,
            )
        if not all(found):
            logger.warning(
                f"{algorithm} restored into {which} that it saved no sampling state of (or that are "
                "unhealthy): those start new episodes (seeded from config.seed)"
            )
