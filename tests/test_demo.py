"""The main job's entry point runs and summarises."""

import math

import pytest

from rllib_damarl import demo

pytestmark = pytest.mark.ray


def test_demo_runs_one_iteration(ray_session, capsys):
    summary = demo.main(["--iterations", "1", "--action-delay", "2"])
    out = capsys.readouterr().out
    assert "iter   1" in out and "summary:" in out
    assert summary["env_steps"] >= 2000 and math.isfinite(summary["last_return"])
