"""experiments/pending_predictability.py: its per-slot R^2, and a tiny navigation checkpoint end to end
(the intersection's run is in tests/test_intersection.py)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "reproduction" / "experiments" / "pending_predictability.py"
spec = importlib.util.spec_from_file_location("pending_predictability", SCRIPT)
pp = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pp)


def test_r2_sums_the_variances_over_each_slots_components():
    rng = np.random.default_rng(0)
    y = rng.standard_normal((1000, 4))  # 2 slots of 2 components
    y[:, 1] = 0.0  # a constant component adds nothing to its slot's variance
    pred = y.copy()
    pred[:, 0] += 0.5  # slot 0: residual 0.25 against variance var(y0)
    r2 = pp.r2(y, pred, groups=2)
    assert r2[0] == pytest.approx(1 - 0.25 / y[:, 0].var())
    assert r2[1] == pytest.approx(1.0)
    assert pp.r2(y, np.zeros_like(y) + y.mean(0), groups=4)[[0, 2, 3]] == pytest.approx(0.0, abs=1e-12)


def test_a_navigation_checkpoint_with_two_pending_actions(ray_session, tmp_path):
    from rllib_damarl import DAMADDPGConfig, with_delays

    config = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": 2, "max_cycles": 10})
        .multi_agent(policies=["agent_0", "agent_1"], policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=2)
        .training(
            num_steps_sampled_before_learning_starts=100, train_batch_size_per_learner=32, env_steps_per_update=20
        )
        .reporting(min_sample_timesteps_per_iteration=200)
        .debugging(seed=0)
    )
    algo = with_delays(config, action_delay=2, aware=False).build_algo()
    try:
        algo.train()
        checkpoint = algo.save_to_path(str(tmp_path / "checkpoint"))
    finally:
        algo.stop()
    out = tmp_path / "pred.json"
    run = subprocess.run(
        [
            sys.executable,
            str(SCRIPT),
            checkpoint,
            "--episodes",
            "4",
            "--exploration-scale",
            "0",
            "0.1",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    rows = json.loads(out.read_text())
    assert [row["exploration_scale"] for row in rows] == [0.0, 0.1]  # one row per scale
    for row in rows:
        assert (row["pending_slots"], row["action_size"]) == (2, 5)  # mpe2's continuous action: 5 components
        assert row["agent_steps"] == 4 * 10 * 2
        for fit in ("linear", "mlp"):
            assert len(row[fit]["r2_per_slot_oldest_first"]) == 2 and np.isfinite(row[fit]["r2_mean"])
            assert set(row[fit]["r2_mean_per_policy"]) == {"agent_0", "agent_1"}  # one regression per policy
            assert row[fit]["r2_greedy_action"] <= 1.0


def test_one_regression_per_policy_recovers_each_policys_own_function():
    """Two policies act by opposite linear functions of the same observation: a pooled fit explains
    nothing, one fit per policy everything (the held-out rows, per slot)."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((4000, 3)).astype(np.float32)
    policy = np.array(["p0", "p1"] * 2000)
    y = np.where((policy == "p0")[:, None], 1.0, -1.0) * (x @ np.array([[1.0], [2.0], [-1.0]]))
    train = np.arange(4000) < 2800
    per_slot, by_policy = pp.held_out_r2(x, y, 1, train, policy, pp.fit_linear)
    assert per_slot[0] == pytest.approx(1.0) and by_policy == {"p0": 1.0, "p1": 1.0}
    pooled, _ = pp.held_out_r2(x, y, 1, train, np.array(["one"] * 4000), pp.fit_linear)
    assert pooled[0] < 0.01
