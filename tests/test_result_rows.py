"""Reading Tune's result rows and plotting them: one row per iteration after a resume, greedy
evaluations only where they ran, curves only where every run measured, readable delay labels."""

from __future__ import annotations

import json

from rllib_damarl.analysis import plotting
from rllib_damarl.integration.env_config import DelayedEnvConfig
from rllib_damarl.tune import result_rows


def row(iteration, steps, train, greedy=None):
    r = {
        "training_iteration": iteration,
        "env_runners": {"num_env_steps_sampled_lifetime": steps, "episode_return_mean": train},
    }
    if greedy is not None:
        r["evaluation"] = {"env_runners": {"episode_return_mean": greedy}}
    return r


def write_trial(directory, rows, params):
    directory.mkdir(parents=True)
    (directory / "params.json").write_text(json.dumps(params))
    (directory / "result.json").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_a_resumed_trial_keeps_the_last_row_of_each_iteration(tmp_path):
    rows = [
        row(1, 100, -9.0),
        row(2, 200, -8.0),
        row(3, 300, -7.0),  # the run up to its interruption
        row(3, 300, -6.5),
        row(4, 400, -6.0),
    ]  # resumed from the iteration-2 checkpoint
    (tmp_path / "result.json").write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"training_it')
    kept = result_rows.read(tmp_path / "result.json")  # the torn last line is skipped
    assert [r["training_iteration"] for r in kept] == [1, 2, 3, 4]
    assert result_rows.training_points(kept) == [(100.0, -9.0), (200.0, -8.0), (300.0, -6.5), (400.0, -6.0)]


def test_an_evaluation_repeated_by_rllib_is_not_a_new_point():
    rows = [
        row(1, 100, -9.0),
        row(2, 200, -8.0, greedy=-5.0),
        row(3, 300, -7.0, greedy=-5.0),
        row(4, 400, -6.0, greedy=-4.0),
    ]
    assert result_rows.greedy_points(rows, evaluation_interval=2) == [(200.0, -5.0), (400.0, -4.0)]
    rows[1]["evaluation"]["num_healthy_workers"] = rows[3]["evaluation"]["num_healthy_workers"] = 1  # as RLlib writes
    assert result_rows.greedy_points(rows, evaluation_interval=None) == [(200.0, -5.0), (400.0, -4.0)]


def spread_params(action_delay, centralized=True):
    from rllib_damarl import DAMADDPGConfig, with_delays

    config = with_delays(
        DAMADDPGConfig()
        .environment("damarl/mpe_spread", env_config={"N": 2})
        .multi_agent(policies={"agent_0", "agent_1"}, policy_mapping_fn=lambda aid, *a, **k: aid)
        .training(centralized_critic=centralized),
        action_delay=action_delay,
    )
    params = config.to_dict()
    assert DelayedEnvConfig.of(params) is not None
    return json.loads(json.dumps(params, default=str))


def test_plot_draws_only_measured_steps_and_labels_per_agent_delays(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    per_agent = {"agent_0": 1, "agent_1": 3}
    for seed, first in ((0, 200), (1, 300)):
        rows = [row(i, 100 * i, -10.0 + i, greedy=-9.0 + i if 100 * i >= first else None) for i in range(1, 6)]
        write_trial(
            tmp_path / f"DAMADDPG_a_{seed}", rows, {**spread_params(per_agent), "seed": seed, "evaluation_interval": 1}
        )
    write_trial(
        tmp_path / "DAMADDPG_b_0", [row(i, 100 * i, -10.0) for i in range(1, 4)], {**spread_params(2), "seed": 0}
    )
    runs = {r["trial"].rsplit("/", 1)[-1]: r for r in plotting.read_runs(tmp_path)}
    assert runs["DAMADDPG_a_1"]["steps"][0] == 300 and runs["DAMADDPG_a_1"]["measure"] == "greedy"
    assert runs["DAMADDPG_a_0"]["delay"] == "agent_0=1, agent_1=3"
    assert runs["DAMADDPG_b_0"]["measure"] == "training" and runs["DAMADDPG_b_0"]["delay"] == "2"
    written = plotting.plot(tmp_path)
    summary = (tmp_path / "summary.md").read_text()
    assert "| DAMA | 2 | training | 1 | -10.00 ± 0.00 |" in summary
    assert "| DAMA | agent_0=1, agent_1=3 | greedy | 2 | -4.00 ± 0.00 |" in summary
    assert [r["delay"] for r in written["rows"]] == ["2", "agent_0=1, agent_1=3"]  # constant delays first
