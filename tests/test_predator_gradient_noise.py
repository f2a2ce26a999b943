"""experiments/predator_gradient_noise.py: the statistics it reports, and one tiny run end to end."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "reproduction" / "experiments" / "predator_gradient_noise.py"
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
    cmd = [
        sys.executable,
        "-m",
        "reproduction.experiments.predator_gradient_noise",
        "--at",
        "1",
        "--batches",
        "2",
        "--variants",
        "DAMA",
        "--out",
        str(out),
    ]
    subprocess.run(cmd, check=True, capture_output=True, cwd=SCRIPT.parents[2])
    ((row,),) = [json.loads(out.read_text())["runs"]]
    (point,) = row["points"]
    assert (row["variant"], row["seed"], row["at"]) == ("DAMA", 0, [1]) and point["env_steps"] >= 1
    assert point["snr"] > 0 and -1 <= point["mean_cosine"] <= 1 and point["grad_norm"] > 0
    mtime = out.stat().st_mtime_ns
    subprocess.run(cmd, check=True, capture_output=True, cwd=SCRIPT.parents[2])  # resumable: the finished run is kept
    assert out.stat().st_mtime_ns == mtime


def test_unexplained():
    q, y = np.array([[1.0, 2.0, 3.0, 4.0]]), np.array([[1.0, 3.0, 3.0, 5.0]])  # errors 0, 1, 0, 1; var y = 8 / 4
    fit = gn.unexplained(q, y)
    assert fit["td_mse"] == pytest.approx(0.5) and fit["target_var"] == pytest.approx(2.0)
    assert fit["unexplained"] == pytest.approx(0.5 / 2.0)
    with pytest.raises(ValueError, match="constant TD targets"):
        gn.unexplained(q, np.ones((1, 4)))


def _trained(ray_session, measure_after: int | None, iterations: int = 3):
    """A fig4 predator-prey DAMA run, ``iterations`` training iterations, measured (both measures)
    after iteration ``measure_after``; its predator weights and an evaluation's return after them."""
    import torch

    from reproduction.records import experiment_of
    from reproduction.trials import trials
    from rllib_damarl.tune import experiment_file as ef

    trial = next(t for t in trials("fig4") if t.name == "predator-prey-DAMA-s0")
    algo = (
        ef.build_config(trial.experiment, experiment_of(trial, gn.ROOT)).evaluation(evaluation_duration=4).build_algo()
    )
    try:
        for i in range(iterations):
            algo.train()
            if i + 1 == measure_after:
                with gn.replay_sampling_kept(algo):
                    gn.actor_gradients(algo, "predator", 2)
                    fit = gn.critic_fit(algo, "predator", 2)
                assert 0 < fit["train_unexplained"] and 0 < fit["heldout_unexplained"]
        weights = algo.learner_group.get_weights()["predator"]
        evaluated = algo.evaluate()["env_runners"]["episode_return_mean"]
    finally:
        algo.stop()
    return torch.cat([torch.as_tensor(w).reshape(-1) for w in weights.values()]), evaluated


def test_measuring_leaves_the_training_as_it_is(ray_session):
    """The measures draw replay minibatches and greedy episodes, yet the run trains and evaluates
    bit for bit as without them (so the points are those of the campaign trial's own training)."""
    import torch

    plain_weights, plain_eval = _trained(ray_session, measure_after=None)
    measured_weights, measured_eval = _trained(ray_session, measure_after=2)
    assert torch.equal(plain_weights, measured_weights)
    assert plain_eval == measured_eval
