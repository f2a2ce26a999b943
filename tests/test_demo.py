"""The main job's entry point trains, evaluates, checkpoints and plots."""

import math

import pytest

from rllib_damarl import DAMADDPG, demo

pytestmark = pytest.mark.ray


def test_demo_short_run(ray_session, tmp_path, capsys):
    summary = demo.main(["--env-steps", "5000", "--eval-every", "5000", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "iter   1" in out and "summary:" in out and "greedy eval" in out
    assert summary["env_steps"] >= 5000 and math.isfinite(summary["final_eval_return"])
    assert (tmp_path / "learning_curve.png").stat().st_size > 1000
    restored = DAMADDPG.from_checkpoint(summary["checkpoint"])
    restored.stop()
