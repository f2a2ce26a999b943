"""A DAMA-DDPG whose checkpoints meet a full disk (for ``tests/test_bad_inputs.py``): it writes its
checkpoint, cuts a file of it short and raises ``OSError(ENOSPC)``, as a save into a full disk does.
A module of its own so that Ray's trial actors import it by name."""

from __future__ import annotations

import errno
from pathlib import Path

from rllib_damarl.algorithms.dama_ddpg import DAMADDPG


class FullDiskDAMADDPG(DAMADDPG):
    def save_checkpoint(self, checkpoint_dir: str) -> None:
        super().save_checkpoint(checkpoint_dir)
        state = Path(checkpoint_dir) / "algorithm_state.pkl"
        state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
        raise OSError(errno.ENOSPC, "No space left on device", str(state))
