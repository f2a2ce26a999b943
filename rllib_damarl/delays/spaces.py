"""Space helpers shared by the envs, the delayed world and the delay-aware observation (a leaf
module: it imports nothing from the package)."""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np


def seed_action_spaces(spaces: Mapping[Hashable, gym.Space], agents: list, seed: int) -> None:
    """Seeds each agent's action space from ``seed`` (agent i in ``agents`` order gets seed + i)."""
    for i, aid in enumerate(agents):
        spaces[aid].seed(int(seed) + i)


def action_encoder(space: gym.Space) -> tuple[int, np.ndarray, np.ndarray, Callable[[Any, np.ndarray], None]]:
    """(width, low, high, write) for encoding one action of ``space`` into a float32 slice."""
    if isinstance(space, gym.spaces.Box):
        width = int(np.prod(space.shape))

        def write(a, out):
            out[:] = np.asarray(a, np.float32).reshape(-1)

        return width, space.low.reshape(-1).astype(np.float32), space.high.reshape(-1).astype(np.float32), write
    if isinstance(space, gym.spaces.Discrete):
        n, start = int(space.n), int(space.start)

        def write(a, out):
            out[:] = 0.0
            out[int(a) - start] = 1.0

        return n, np.zeros(n, np.float32), np.ones(n, np.float32), write
    if isinstance(space, gym.spaces.MultiDiscrete):
        nvec = space.nvec.reshape(-1).astype(int)
        starts = np.asarray(space.start).reshape(-1).astype(int)
        offsets = np.concatenate([[0], np.cumsum(nvec)[:-1]])
        width = int(nvec.sum())

        def write(a, out):
            out[:] = 0.0
            out[offsets + np.asarray(a).reshape(-1).astype(int) - starts] = 1.0

        return width, np.zeros(width, np.float32), np.ones(width, np.float32), write
    raise ValueError(f"unsupported action space {space!r}")
