"""damarl/intersection: RLlib's env check, solvable but not trivial, delays wrap it, rendering."""

from __future__ import annotations

import numpy as np
import pytest
from ray.rllib.utils.pre_checks.env import check_multiagent_environments

from rllib_damarl import DelayedMultiAgentEnv
from rllib_damarl.envs import IntersectionEnv


def opposite_pairs_first(env):
    """Scripted: south and north (no conflict between opposite left turns) go at once; west and
    east wait until both have finished, then go."""
    first_done = env.arrived[0] and env.arrived[2]
    return {
        a: np.array([1.0 if i in (0, 2) or first_done else -1.0], np.float32) for i, a in enumerate(env.possible_agents)
    }


def constant_speed(env):
    return {a: np.zeros(1, np.float32) for a in env.possible_agents}


def outcomes(policy, episodes=50):
    env = IntersectionEnv()
    counts = {"success": 0, "crash": 0, "stuck": 0}
    for ep in range(episodes):
        env.reset(seed=ep)
        while True:
            _, _, term, trunc, infos = env.step(policy(env))
            if term["__all__"] or trunc["__all__"]:
                break
        counts[env.outcome] += 1
        assert infos["veh_0"]["outcome"] == env.outcome
        assert env.episode_metrics()[f"{env.outcome}_rate"] == 1.0
    return counts


def test_task_is_solvable_and_not_trivial():
    scripted = outcomes(opposite_pairs_first)
    assert scripted["success"] >= 48, scripted  # >= 95% of 50 seeded episodes
    cruising = outcomes(constant_speed)
    assert cruising["crash"] > 25, cruising  # most constant-speed episodes crash


def episode_return(env, policy, seed):
    env.reset(seed=seed)
    total = 0.0
    while True:
        _, rew, term, trunc, _ = env.step(policy(env))
        total += rew["veh_0"]
        if term["__all__"] or trunc["__all__"]:
            return total


def test_reward_values_and_optional_progress_shaping():
    """Sparse by default (+1 all arrived, -1 crash, else 0); with progress_reward the shaping adds
    exactly progress_reward over a successful episode and less when the episode stops early."""
    sparse, shaped = IntersectionEnv(), IntersectionEnv({"progress_reward": 0.5})
    for seed in range(6):
        r_sparse = episode_return(sparse, opposite_pairs_first, seed)
        r_shaped = episode_return(shaped, opposite_pairs_first, seed)
        assert sparse.outcome == shaped.outcome == "success"
        assert r_sparse == 1.0 and r_shaped == pytest.approx(1.5)
        cruise_sparse = episode_return(sparse, constant_speed, seed)
        cruise_shaped = episode_return(shaped, constant_speed, seed)
        if sparse.outcome == "crash":
            assert cruise_sparse == -1.0 and -1.0 < cruise_shaped < -0.5
    stopped = IntersectionEnv({"progress_reward": 0.5, "duration": 2})
    brake = episode_return(stopped, lambda env: {a: np.array([-1.0], np.float32) for a in env.possible_agents}, 0)
    assert stopped.outcome == "stuck" and 0.0 < brake < 0.5


def test_optional_clock_and_terminal_time_out():
    """observe_time appends the fraction of the time limit left; with a timeout_reward the time-out
    is a terminal failure paying it (not a bootstrapped truncation); that needs the clock."""
    brake = {f"veh_{i}": np.array([-1.0], np.float32) for i in range(4)}
    env = IntersectionEnv({"observe_time": True, "timeout_reward": -1.0, "policy_frequency": 5, "duration": 2})
    obs, _ = env.reset(seed=0)
    assert env.observation_spaces["veh_0"].shape == obs["veh_0"].shape == (17,) and obs["veh_2"][-1] == 1.0
    for t in range(1, env.max_episode_steps + 1):
        obs, rew, term, trunc, _ = env.step(brake)
        assert obs["veh_0"][-1] == pytest.approx(1.0 - t / env.max_episode_steps)
    assert term["__all__"] and not trunc["__all__"] and rew["veh_3"] == -1.0 and env.outcome == "stuck"
    clock_only = IntersectionEnv({"observe_time": True, "policy_frequency": 5, "duration": 2})
    clock_only.reset(seed=0)
    for _ in range(clock_only.max_episode_steps):
        _, rew, term, trunc, _ = clock_only.step(brake)
    assert trunc["__all__"] and not term["__all__"] and rew["veh_0"] == 0.0
    with pytest.raises(ValueError, match="timeout_reward .* needs observe_time=True"):
        IntersectionEnv({"timeout_reward": -1.0})
    check_multiagent_environments(
        DelayedMultiAgentEnv(IntersectionEnv({"observe_time": True, "timeout_reward": -1.0}), action_delay_s=0.4)
    )


@pytest.mark.parametrize("delayed", [False, True])
def test_rllib_env_check(delayed):
    env = IntersectionEnv()
    if delayed:
        env = DelayedMultiAgentEnv(env, action_delay_s=0.8)
        assert env.delays["veh_0"].action_steps == 8  # dt 0.1 s
    check_multiagent_environments(env)


def test_observation_layout_own_vehicle_first():
    env = IntersectionEnv()
    obs, _ = env.reset(seed=0)
    assert obs["veh_0"].shape == (16,)
    np.testing.assert_allclose(obs["veh_1"][:4], obs["veh_0"][4:8])  # veh_1's own row is veh_0's second
    np.testing.assert_allclose(obs["veh_0"][:2], env.vehicles[0].position / 100, rtol=1e-6)


def test_policy_frequency_sets_dt_and_the_step_limit():
    env = IntersectionEnv({"policy_frequency": 5, "simulation_frequency": 10, "duration": 4})
    assert env.dt == 0.2 and env.max_episode_steps == 20
    env.reset(seed=1)
    steps = 0
    while True:
        _, _, term, trunc, _ = env.step({a: np.array([-1.0], np.float32) for a in env.possible_agents})
        steps += 1
        if term["__all__"] or trunc["__all__"]:
            break
    assert steps == 20 and env.outcome == "stuck"  # everybody braked: truncated on the step count
    with pytest.raises(ValueError, match="unknown env_config keys"):
        IntersectionEnv({"lanes": 2})


def test_headless_rendering_draws_something():
    env = IntersectionEnv({"render_mode": "rgb_array"})
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 4  # road, lane marks, vehicles: not a blank frame
    env.close()


def test_learning_run_script_end_to_end(tmp_path):
    """experiments/intersection_learning.py (docs/results.md's command), shortened: it trains the
    tuned example, checkpoints at each validation point, tests two checkpoints, and the plot
    script turns its JSON into the curves and the table; the predictability diagnostic runs on its
    checkpoint. A seed reproduces its run exactly, whatever the hash seed of the process and however
    many validation episodes it plays."""
    import json
    import os
    import pickle
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def launch(out: Path, curve_episodes: int, hash_seed: str):
        return subprocess.Popen(
            [
                sys.executable,
                str(root / "reproduction" / "experiments" / "intersection_learning.py"),
                "--variant",
                "MA",
                "--delay-s",
                "0.4",
                "--steps",
                "2000",
                "--eval-every",
                "1000",
                "--curve-episodes",
                str(curve_episodes),
                "--eval-episodes",
                "2",
                "--out",
                str(out),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONHASHSEED": hash_seed},
        )

    runs = [launch(tmp_path, 1, "1"), launch(tmp_path / "again", 2, "2")]
    for run in runs:
        _, err = run.communicate(timeout=600)
        assert run.returncode == 0, err[-2000:]
    record = json.loads((tmp_path / "MA_0.4s_s0.json").read_text())
    again = json.loads((tmp_path / "again" / "MA_0.4s_s0.json").read_text())
    assert record["config"]["action_delay_s"] == 0.4 and record["config"]["aware"] is False
    assert record["test_episodes"] == 2 and record["curve"][-1]["env_steps"] >= 2000
    for which in ("final", "selected"):
        rates = [record[which][k] for k in ("success", "crash", "stuck")]
        assert sum(rates) == pytest.approx(1.0) and Path(record[which]["checkpoint"]).is_dir()
    assert [c["env_steps"] for c in again["curve"]] == [c["env_steps"] for c in record["curve"]]
    for aid in ("veh_0", "veh_3"):
        weights = [
            pickle.loads(
                (
                    Path(r["final"]["checkpoint"])
                    / "learner_group"
                    / "learner"
                    / "rl_module"
                    / aid
                    / "module_state.pkl"
                ).read_bytes()
            )
            for r in (record, again)
        ]
        for name, value in weights[0].items():
            np.testing.assert_array_equal(value, weights[1][name])
    plot = subprocess.run(
        [
            sys.executable,
            str(root / "reproduction" / "experiments" / "plot_intersection_learning.py"),
            str(tmp_path),
            str(tmp_path / "curves.png"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert plot.returncode == 0, plot.stderr[-2000:]
    assert (tmp_path / "curves.png").stat().st_size > 0 and "| 0.4 s | MA | final |" in plot.stdout
    # The pending-action predictability diagnostic (docs/results.md) on the same checkpoint.
    diag = subprocess.run(
        [
            sys.executable,
            str(root / "reproduction" / "experiments" / "pending_predictability.py"),
            record["final"]["checkpoint"],
            "--episodes",
            "4",
            "--exploration-scale",
            "0.2",
            "--out",
            str(tmp_path / "pred.json"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert diag.returncode == 0, diag.stderr[-2000:]
    (row,) = json.loads((tmp_path / "pred.json").read_text())
    assert row["pending_slots"] == 2 and row["exploration_scale"] == 0.2  # 0.4 s at 5 Hz: 2 pending actions
    for fit in ("linear", "mlp"):
        assert len(row[fit]["r2_per_slot_oldest_first"]) == 2 and np.isfinite(row[fit]["r2_mean"])
