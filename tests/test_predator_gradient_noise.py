"""experiments/predator_gradient_noise.py: the statistics it reports, and one tiny run end to end."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "predator_gradient_noise.py"
spec = importlib.util.spec_from_file_location("predator_gradient_noise", SCRIPT)
gn = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gn)


def test_gradient_stats():
    # mean (3, 4) (|mean|^2 = 25); deviations +-(1, 0) and +-(0, 2): mean |g - mean|^2 = (1 + 1 + 4 + 4) / 4
    grads = np.array([[4.0, 4.0], [2.0, 4.0], [3.0, 6.0], [3.0, 2.0]])
    stats = gn.gradient_stats(grads)
    assert stats["snr"] == pytest.approx(25 / 2.5)
    unit = grads / np.linalg.norm(grads, axis=1, keepdims=True)
    pairs = [unit[i] @ unit[j] for i in range(4) for j in range(4) if i != j]
    assert stats["mean_cosine"] == pytest.approx(np.mean(pairs))
    assert stats["grad_norm"] == pytest.approx(np.linalg.norm(grads, axis=1).mean())
    with pytest.raises(ValueError, match="noise is zero"):
        gn.gradient_stats(np.ones((3, 5)))


def test_a_tiny_run_measures_the_predators_actor_gradient(tmp_path):
    """The script's command, shortened (its own process: it starts its own local Ray)."""
    import json
    import subprocess
    import sys

    out = tmp_path / "noise.json"
    cmd = [sys.executable, str(SCRIPT), "--at", "1", "--batches", "2", "--variants", "DAMA", "--out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True)
    ((row,),) = [json.loads(out.read_text())["runs"]]
    (point,) = row["points"]
    assert (row["variant"], row["seed"], row["at"]) == ("DAMA", 0, [1]) and point["env_steps"] >= 1
    assert point["snr"] > 0 and -1 <= point["mean_cosine"] <= 1 and point["grad_norm"] > 0
    mtime = out.stat().st_mtime_ns
    subprocess.run(cmd, check=True, capture_output=True)  # resumable: the finished run is kept
    assert out.stat().st_mtime_ns == mtime
