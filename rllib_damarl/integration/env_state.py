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
"""

from __future__ import annotations

import copyreg
import io
import pickle
import sys
from typing import Any

from gymnasium.utils import EzPickle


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
