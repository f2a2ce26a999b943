"""The reproduction campaigns: trial definitions, the resume logic and result files, the report's
intervals, tests and verdicts (:mod:`tests.test_verdict_rule` checks the rule itself: its error rates,
Holm's correction and the family), and the CLI's errors. Trials here train for a few hundred env
steps; the real budgets never run in CI."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from reproduction import __main__ as campaign_cli
from reproduction import markers, packing, records, report, resume, scheduler, status, training, trials
from reproduction.report import dama_ppo, delay_models, fig5, gradient_noise, intersection, paper, table2
from reproduction.report.cells import label_text
from reproduction.report.comparisons import OURS, PAPER, Family
from reproduction.trials import Trial
from rllib_damarl.analysis.stats import bootstrap_ci

ROOT = Path(__file__).resolve().parents[1]


def t95(values, scale: float = 1.0) -> str:
    """A cell as the report prints it, "mean [low, high] (n=N)", with Student's t 95% interval of the
    mean computed here from scipy (not by the report's code)."""
    v = np.asarray(values, float) * scale
    sem = v.std(ddof=1) / np.sqrt(v.size)
    low, high = (v.mean(), v.mean()) if sem == 0 else scipy.stats.t.interval(0.95, v.size - 1, v.mean(), sem)
    return f"{v.mean():.2f} [{low:.2f}, {high:.2f}] (n={v.size})"


def p_text(p: float) -> str:
    """A p-value as the claims tables print it: 3 decimals, or 1 significant digit below 0.001."""
    return f"{p:.3f}" if p >= 0.001 else f"{p:.0e}"


def settled(render):
    """``render(family)`` repeated, as the page renders a section, until the comparisons it asks for are
    the set its family was corrected in; the last rendering's output."""
    family = Family()
    for _ in range(8):
        out = render(family)
        if family.settle():
            return out
    raise AssertionError("the family never settled")


# -- definitions ------------------------------------------------------------------------------------
def test_campaigns_define_the_issues_trials():
    assert {c: len(trials.trials(c)) for c in trials.CAMPAIGNS} == {
        "fig4": 1 + 5 * 12 + 12 + 12 + 6 + 6,
        "fig5": 220,
        "table2": 60,
        "intersection": 50,
        "delay-models": 5 * 3,
        "dama-ppo": 1 + 3 * 2 * 5,  # the pilot, then 3 variants x k=1, 4 x 5 seeds
    }
    for campaign in trials.CAMPAIGNS:
        for t in trials.trials(campaign):
            assert isinstance(t.seed, int) and t.seed >= 0  # explicit seeds, never unseeded
    assert all(
        records.experiment_of(t)["stop"] == {"num_env_steps_sampled_lifetime": 750_000} for t in trials.trials("table2")
    )  # 30,000 episodes
    fig5 = trials.trials("fig5")
    assert sum(t.labels["k"] == 0 for t in fig5) == 5 * 4  # k=0 once per panel and seed


def test_fig4_predators_train_against_the_frozen_prey_of_one_ddpg_run():
    fig4 = {t.name: t for t in trials.trials("fig4")}
    source = fig4[trials.PREY_SOURCE]
    assert source.keep_modules == ["prey"] and source.overrides["aware"] is False
    predators = [t for t in fig4.values() if t.labels.get("task") == "predator-prey"]
    ablation = [t for t in fig4.values() if t.labels.get("task") == trials.PREDATOR_CRITIC_TASK]
    current = [t for t in fig4.values() if t.labels.get("task") == trials.CURRENT_ACTIONS_TASK]
    assert len(predators) == 20 and len(ablation) == 6 and len(current) == 6
    assert all(t.overrides["critic_policies"] == ["predator"] for t in ablation)
    assert all(t.overrides["actor_loss_others"] == "policy" and "critic_policies" not in t.overrides for t in current)
    from rllib_damarl.tune import experiment_file as ef

    config = ef.build_config(ablation[0].experiment, records.experiment_of(ablation[0]))
    assert config.critic_policies == ["predator"] and config.get_config_for_module("prey").centralized_critic is False
    config = ef.build_config(current[0].experiment, records.experiment_of(current[0]))
    assert config.actor_loss_others == "policy" and config.critic_policies is None
    table = [t for t in fig4.values() if t.labels.get("task") == trials.PREDATOR_TABLE_TASK]
    assert len(table) == 12
    config = ef.build_config(table[0].experiment, records.experiment_of(table[0]))
    predator, prey = config.get_config_for_module("predator"), config.get_config_for_module("prey")
    assert (predator.gamma, predator.actor_hiddens, predator.critic_hiddens) == (0.99, [128, 128], [128, 128])
    assert (prey.gamma, prey.actor_hiddens, prey.critic_hiddens) == (0.95, [64, 64], [64, 64])  # the frozen module's
    for t in predators + ablation + current + table:
        assert t.needs == [trials.PREY_SOURCE]
        assert t.overrides["policies_to_train"] == ["predator"]
        assert t.overrides["load_policies"] == {"prey": trials.kept_module("fig4", trials.PREY_SOURCE, "prey")}


@pytest.mark.parametrize("campaign", sorted(trials.CAMPAIGNS))
def test_every_kind_of_trial_builds_from_its_tuned_example(campaign):
    from rllib_damarl.tune import experiment_file as ef

    seen = set()
    for t in trials.trials(campaign):
        kind = (t.experiment, tuple(sorted(t.overrides)))
        if kind in seen or t.needs:  # dependent trials need their source's module on disk
            continue
        seen.add(kind)
        exp = records.experiment_of(t)
        config = ef.build_config(t.experiment, exp)
        assert config.seed == t.seed
        for key, value in t.overrides.items():
            if "." not in key and key not in ("aware", "observe_delay", "action_delay", "action_delay_s", "seed"):
                assert getattr(config, key) == value, key


def test_unknown_campaign_is_an_error():
    with pytest.raises(ValueError, match="unknown campaign"):
        trials.trials("fig9")


# -- the report's statistics ------------------------------------------------------------------------
def test_bootstrap_ci_is_deterministic_and_brackets_the_mean():
    v = [-45.0, -44.0, -46.5, -43.2, -44.9]
    m, lo, hi = bootstrap_ci(v)
    assert m == pytest.approx(np.mean(v)) and lo < m < hi
    assert (m, lo, hi) == bootstrap_ci(v)
    assert min(v) <= lo and hi <= max(v)
    assert bootstrap_ci([3.0]) == (3.0, 3.0, 3.0)
    wide = bootstrap_ci([0.0, 10.0, 0.0, 10.0])
    assert wide[2] - wide[1] > hi - lo
    # the slow reference: resample with replacement by hand, take the 2.5% and 97.5% quantiles of the means
    rng = np.random.default_rng(1)
    means = [np.mean(rng.choice(v, size=len(v))) for _ in range(20_000)]
    assert (lo, hi) == pytest.approx((np.quantile(means, 0.025), np.quantile(means, 0.975)), abs=0.1)
    with pytest.raises(ValueError):
        bootstrap_ci([])
    with pytest.raises(ValueError):
        bootstrap_ci([1.0, float("nan")])


def test_binomial_ci_is_clopper_pearson_and_keeps_zero_events_uncertain():
    """The exact interval of a fraction (scipy.stats.beta.ppf's Clopper-Pearson bounds, to 1e-6): 0 of
    10 failed runs is [0, 0.31], not the bootstrap's [0, 0]; and against 4 of 15 the report's test of
    fractions (Fisher's exact) is inconclusive where Welch's t on the same 0/1 values would say "holds"."""
    from rllib_damarl.analysis.stats import binomial_ci, bootstrap_ci

    for (k, n), (low, high) in {
        (0, 10): (0.0, 0.308497),
        (4, 15): (0.077872, 0.551003),
        (1, 20): (0.001265, 0.248733),
        (10, 10): (0.691503, 1.0),
    }.items():
        fraction, lo, hi = binomial_ci(k, n)
        assert fraction == k / n and lo == pytest.approx(low, abs=1e-6) and hi == pytest.approx(high, abs=1e-6)
    assert binomial_ci(3, 10, level=0.99)[1] < binomial_ci(3, 10)[1]  # a higher level, a wider interval
    none_failed, four_failed = [0.0] * 10, [1.0] * 4 + [0.0] * 11
    assert bootstrap_ci(none_failed) == (0.0, 0.0, 0.0)
    # Fisher's two-sided p: 4 failures among 25 runs, x of them in A's 10 with P(x) = C(4, x) C(21, 10 - x) / C(25, 10);
    # P(0) = 0.108 (observed), P(1) = 0.360, P(2) = 0.374, P(3) = 0.142, P(4) = 0.017: p = P(0) + P(4) = 0.125.
    exact = report.compare(none_failed, four_failed, fraction=True)
    assert exact.test == "Fisher exact" and exact.diff == pytest.approx(-4 / 15)
    assert exact.p == pytest.approx((math.comb(21, 10) + math.comb(21, 6)) / math.comb(25, 10))
    assert report.decide(exact, exact.p, higher_is_better=False) == "inconclusive"
    welch = report.compare(none_failed, four_failed)  # A has no spread: the t-test sees B's alone
    assert welch.p == pytest.approx(scipy.stats.ttest_ind(none_failed, four_failed, equal_var=False).pvalue)
    assert welch.p < 0.05 and report.decide(welch, welch.p, higher_is_better=False) == "holds"
    cells = report.Cells(
        [
            {"trial": {"labels": {"variant": v}}, "final_eval": {"success_rate": {"mean": s}}}
            for v, runs in (("DAMA", none_failed), ("MA", four_failed))
            for s in (0.2 if failed else 0.9 for failed in runs)
        ]
    )  # the same counts as runs whose greedy success rate ends below 50%
    assert cells.ci(report.FAILED_RUN, variant="DAMA") == binomial_ci(0, 10)
    from_cells = cells.compare(report.FAILED_RUN, {"variant": "DAMA"}, {"variant": "MA"})
    assert (from_cells.test, from_cells.p, from_cells.a_n, from_cells.b_n) == ("Fisher exact", exact.p, 10, 15)
    assert cells.verdict(report.FAILED_RUN, {"variant": "DAMA"}, {"variant": "MA"}, False) == "inconclusive"
    for bad in ((3, 2, 0.95), (-1, 5, 0.95), (0, 0, 0.95), (1, 5, 1.0)):
        with pytest.raises(ValueError, match="0 <= events <= n"):
            binomial_ci(*bad)


def test_cell_tables_order_delays_numerically():
    """Rows run k=0, 1, 2, 10 (not the text order 0, 1, 10, 2), per task and dt."""
    records = [
        {
            "trial": {"labels": {"task": task, "dt": 0.1, "k": k}},
            "seed": 0,
            "final_eval": {"team_return": {"mean": -float(k)}},
        }
        for task in ("navigation", "communication")
        for k in (10, 2, 0, 1)
    ]
    for table in (report.cells_table, report.per_seed_table):
        rows = [
            line.split(" | ")[:3] for line in table(report.Cells(records), ["task", "dt", "k"], ["team_return"])[2:]
        ]
        assert [(task.lstrip("| "), int(k)) for task, _, k in rows] == [
            (task, k) for task in ("communication", "navigation") for k in (0, 1, 2, 10)
        ]


def test_fig5_gap_and_its_growth(tmp_path):
    """Gap DAMA - MA per delay and gap(k=10) - gap(k=1): the difference of the seed means, with Welch's
    interval and test once both variants have 2 seeds; a gap that widens from 1 to 9 "grows" (holds, by
    its p corrected in the paper's family), and the plot draws the gap bars with those intervals."""
    ret = {
        ("DAMA", 1): [-10.0, -11.0],
        ("MA", 1): [-11.0, -12.0],
        ("DAMA", 10): [-20.0, -21.0],
        ("MA", 10): [-29.0, -30.0],
    }
    records = [
        {
            "trial": {"labels": {"task": "navigation", "dt": 0.2, "k": k, "variant": v}},
            "seed": seed,
            "final_eval": {"team_return": {"mean": x}},
        }
        for (v, k), xs in ret.items()
        for seed, x in enumerate(xs)
    ]
    cells = report.Cells(records)
    gap, n = fig5.gap(cells, "navigation", 0.2, (1,))
    welch = scipy.stats.ttest_ind(ret["DAMA", 1], ret["MA", 1], equal_var=False)
    assert n == 2 and gap.value == pytest.approx(1.0) and gap.p_two_sided == pytest.approx(welch.pvalue)
    assert (gap.low, gap.high) == pytest.approx(tuple(welch.confidence_interval(0.95)))
    # The growth (DAMA10 - MA10) - (DAMA1 - MA1) = 9 - 1 = 8: each of the four groups has variance 0.5 over
    # 2 seeds, so se^2 = 4 * 0.5 / 2 = 1 and Satterthwaite's df = 1^2 / (4 * 0.25^2 / 1) = 4; t = 8.
    growth, _ = fig5.gap(cells, "navigation", 0.2, (10, 1))
    p = 2 * scipy.stats.t.sf(8.0, 4)
    half = scipy.stats.t.ppf(0.975, 4)
    assert (growth.value, growth.low, growth.high, growth.df) == pytest.approx((8.0, 8.0 - half, 8.0 + half, 4.0))
    assert growth.p_two_sided == pytest.approx(p) and p < 0.05
    assert fig5.gap(report.Cells(records[:-1]), "navigation", 0.2, (10,)) == (None, 1)
    row = settled(lambda f: fig5.gap_table(report.Cells(records, {PAPER: f, OURS: Family()}))[-1])
    assert row.startswith("| navigation | 0.2 | 1.00 [") and row.count("(0 seeds)") == 3  # k=2, 4, 7 not run
    # one comparison in the family: its corrected p is its own
    assert row.endswith(f"| 8.00 [{8 - half:.2f}, {8 + half:.2f}] (n=2) | {p:.3f} | {p:.3f} | **holds** |")
    assert fig5._plot(cells, tmp_path / "fig5.png").stat().st_size > 0


def test_late_swing_is_the_range_of_the_greedy_evaluations_in_the_last_40_percent():
    """A run's late swing reads its curve's greedy evaluations from 60% of its env steps on (not the
    training returns, not earlier evaluations); the Fig. 5 table pools each variant's runs at k>=1 and
    shows k=0's run on its own."""

    def record(k, variant, evals, seed=0):
        curve = [
            {"env_steps": 100 * (i + 1), "train_return": -1000.0, **({"eval_return": e} if e is not None else {})}
            for i, e in enumerate(evals)
        ]
        return {
            "trial": {"labels": {"task": "navigation", "dt": 0.2, "k": k, "variant": variant}},
            "seed": seed,
            "env_steps": 100 * len(evals),
            "curve": curve,
            "final_eval": {"team_return": {"mean": 0.0}},
        }

    # evaluations at 100..1000 env steps: the last 40% are those at 600..1000
    r = record(1, "DAMA", [-500.0, None, -10.0, None, -90.0, -40.0, None, -30.0, -45.0, -35.0])
    assert report.metric(r, report.LATE_SWING) == pytest.approx(15.0)  # -30 - (-45); -90 (at 500) is earlier
    assert report.metric(record(1, "DAMA", [None] * 8 + [-1.0, None]), report.LATE_SWING) is None
    records = [
        record(1, "DAMA", [None] * 6 + [-1.0, -3.0, None, None], seed=0),
        record(4, "DAMA", [None] * 6 + [-1.0, -5.0, None, None], seed=0),
        record(1, "MA", [None] * 6 + [-1.0, -11.0, None, None], seed=0),
        record(1, "MA", [None] * 6 + [-1.0, -21.0, None, None], seed=1),
        record(0, "DAMA", [None] * 6 + [-1.0, -2.0, None, None], seed=0),
    ]
    row = next(line for line in fig5.swing_table(report.Cells(records)) if line.startswith("| navigation | 0.2 |"))
    # DAMA's swings 2 and 4, MA's 10 and 20: the mean with Student's t interval over the two runs, mean
    # +- t(0.975, df 1) * s / sqrt(2) = 12.71 * 1 (DAMA) or 12.71 * 5 (MA)
    half = scipy.stats.t.ppf(0.975, 1)
    assert row == (
        f"| navigation | 0.2 | (1 seed) | 3.00 [{3 - half:.2f}, {3 + half:.2f}] (n=2) | "
        f"15.00 [{15 - 5 * half:.2f}, {15 + 5 * half:.2f}] (n=2) |"
    )
    assert row == f"| navigation | 0.2 | (1 seed) | {t95([2.0, 4.0])} | {t95([10.0, 20.0])} |"
    assert fig5.swing_table(report.Cells([])) == []


def test_crossed_bootstrap_resamples_each_sides_runs():
    """A cross-play cell (3 predator runs x 3 prey runs) whose spread comes from one strong predator
    run: resampling the 9 pairs as if independent understates the interval; the two-way bootstrap
    does not. A cell must hold every pair of its runs exactly once."""
    from rllib_damarl.analysis.stats import bootstrap_crossed_ci

    m = np.array([[1.0, 1.1, 0.9], [1.0, 0.9, 1.1], [3.0, 3.1, 2.9]])
    mean, lo, hi = bootstrap_crossed_ci(m)
    naive = bootstrap_ci(m.ravel())
    assert mean == pytest.approx(m.mean()) and lo < mean < hi and (hi - lo) > 1.2 * (naive[2] - naive[1])
    assert bootstrap_crossed_ci(np.full((2, 3), 2.0)) == (2.0, 2.0, 2.0)
    for bad in (np.zeros(3), np.zeros((0, 2)), [[1.0, float("nan")]]):
        with pytest.raises(ValueError):
            bootstrap_crossed_ci(bad)
    records = [
        {
            "trial": {"labels": {"predators": "DA", "prey": "DDPG"}},
            "pair": (f"pred-{i}", f"prey-{j}"),
            "final_eval": {"touches_per_episode": {"mean": m[i, j]}},
        }
        for i in range(3)
        for j in range(3)
    ]
    assert report.Cells(records).ci("touches_per_episode", predators="DA") == (mean, lo, hi)
    with pytest.raises(ValueError, match="not every pair of its 3 x 3 runs once"):
        report.Cells(records[:-1]).ci("touches_per_episode", predators="DA")


def test_verdict_rule():
    """The report's cells and verdicts (each comparison here alone in its family, so its corrected p is its
    own): a cell is its seed mean with Student's t interval; "A is better than B" is Welch's t-test of the
    two cells (holds, does not hold, inconclusive by p < 0.05 and the direction; pending below 2 seeds);
    "A is below a number" is the one-sample t-test, which at 3 seeds cannot tell 0.28 from 0.4 (the
    range of three values is no 95% interval) and at 5 seeds of the same spread can."""

    def cells(**cell_values) -> report.Cells:
        return report.Cells(
            [
                {"trial": {"labels": {"variant": name}}, "final_eval": {"team_return": {"mean": v}}}
                for name, values in cell_values.items()
                for v in values
            ]
        )

    a, b, close = (10.0, 9.0, 11.0), (5.0, 4.0, 6.0), (9.5, 8.5, 10.5)
    c = cells(A=a, B=b, C=close, D=(7.0,))
    A, B, C, D = ({"variant": v} for v in "ABCD")
    assert c.ci("team_return", **A) == pytest.approx((10.0, *scipy.stats.t.interval(0.95, 2, 10.0, 1 / np.sqrt(3))))
    assert c.ci("team_return", **D) is None  # one seed: no interval
    welch = scipy.stats.ttest_ind(a, b, equal_var=False)
    comparison = c.compare("team_return", A, B)
    assert (comparison.test, comparison.diff, comparison.p) == ("Welch t", 5.0, pytest.approx(welch.pvalue))
    assert (comparison.low, comparison.high) == pytest.approx(tuple(welch.confidence_interval(0.95)))
    assert welch.pvalue < 0.05 and scipy.stats.ttest_ind(a, close, equal_var=False).pvalue > 0.05

    def verdict(cells_, x, y, higher_is_better=True):
        one = report.Cells(cells_.records)  # a family of its own
        return one.verdict("team_return", x, y, higher_is_better)

    assert verdict(c, A, B) == "holds" and verdict(c, B, A) == "does not hold"
    assert verdict(c, A, C) == "inconclusive"
    assert verdict(c, A, B, higher_is_better=False) == "does not hold"
    assert verdict(c, B, A, higher_is_better=False) == "holds"
    assert verdict(c, D, B) == "pending" and verdict(c, A, D) == "pending"
    assert c.corrected_p("team_return", A, D) is None
    # "below 40%" (lower is better) against the number: p from scipy's one-sample t-test
    against = {
        "below, 3 seeds": ((0.3, 0.2, 0.35), "inconclusive"),
        "below, 5 seeds": ((0.3, 0.2, 0.35, 0.25, 0.3), "holds"),
        "above, 5 seeds": ((0.5, 0.45, 0.6, 0.55, 0.5), "does not hold"),
        "at it": ((0.4, 0.3, 0.5), "inconclusive"),
    }
    n = cells(**{name: values for name, (values, _) in against.items()})
    for name, (values, expected) in against.items():
        one_sample = n.compare("team_return", {"variant": name}, 0.4)
        assert one_sample.test == "one-sample t" and one_sample.b_n is None
        assert one_sample.p == pytest.approx(scipy.stats.ttest_1samp(values, 0.4).pvalue)
        assert verdict(n, {"variant": name}, 0.4, higher_is_better=False) == expected, name


def _fake_record(t: Trial, value: float, env_steps: int = 625_000) -> dict:
    return {
        "schema": records.SCHEMA,
        "trial": t.spec(),
        "seed": t.seed,
        "env_steps": env_steps,
        "final_eval": {
            "episodes": 100,
            "team_return": {"mean": value, "std": 1.0},
            "agent_returns": {"agent_0": {"mean": value, "std": 1.0}},
        },
        "curve": [{"env_steps": s, "eval_return": value * s / env_steps} for s in (62_500, 625_000)],
        "wall_s": 1800.0,
        "git": {"commit": "x", "dirty": False},
    }


def test_report_verdicts_from_result_files(tmp_path):
    level = {"DAMA": -40.0, "MA": -45.0, "DA": -50.0, "DDPG": -60.0}
    out = tmp_path / "docs" / "data" / "reproduction" / "fig4"
    out.mkdir(parents=True)
    for t in trials.trials("fig4"):
        if t.labels["task"] == "navigation":
            rec = _fake_record(t, level[t.labels["variant"]] + 0.3 * t.seed)
            rec["git"] = {"commit": "abcdef0123" if t.seed < 2 else "9876543210", "dirty": t.seed == 4}
            if t.seed == 3 and t.labels["variant"] in ("DAMA", "MA"):
                rec["resumed"] = [{"env_steps": 300_000, "wall_s": 600.0, "at": "2026-12-17T10:00:00+0000"}]
            (out / f"{t.name}.json").write_text(json.dumps(rec))
    stray = _fake_record(trials.trials("fig4")[1], 0.0)
    stray["trial"]["overrides"] = {"seed": 99}  # a redefined trial: not counted
    (out / "stray.json").write_text(json.dumps({**stray, "trial": {**stray["trial"], "name": "gone"}}))
    page = report.report(root=tmp_path).read_text()
    assert "| fig4 | 97 | 20 |" in page
    assert "critics without the prey" not in page  # no ablation runs yet
    nav = [line for line in page.splitlines() if line.startswith('| "DAMA outperforms') and "| navigation |" in line]
    assert len(nav) == 5 and all("**holds**" in line for line in nav)
    comm = [line for line in page.splitlines() if "| communication |" in line and "outperforms" in line]
    assert comm and all("**pending**" in line for line in comm)
    assert "**In short** (by the verdict rule, over the 36 comparisons of the table below): 5 hold, 31 pending." in page
    assert "- **holds**: navigation (team_return): DAMA > MA, DAMA > DA, DAMA > DDPG, MA > DDPG, DA > DDPG\n" in page
    assert "where the centralized variants trail" not in page  # no predator-prey runs yet
    assert (tmp_path / "docs" / "img" / "reproduction" / "fig4.png").is_file()
    assert report.VERDICT_RULE in page
    assert (
        "Code: `abcdef0` (8 trials), `9876543` (8 trials), `9876543` with uncommitted changes (4 trials); "
        "2 trials continued from resume points, bit for bit (" in page
    )


def test_report_tests_the_predator_critic_ablation_when_its_runs_exist(tmp_path):
    """Predators' summed return: the critic without the prey helps DAMA (holds), not MA (does not)."""
    level = {
        ("predator-prey", "DAMA"): 30.0,
        ("predator-prey", "MA"): 45.0,
        ("predator-prey", "DA"): 70.0,
        ("predator-prey", "DDPG"): 50.0,
        (trials.PREDATOR_CRITIC_TASK, "DAMA"): 60.0,
        (trials.PREDATOR_CRITIC_TASK, "MA"): 40.0,
        (trials.CURRENT_ACTIONS_TASK, "DAMA"): 75.0,
        (trials.CURRENT_ACTIONS_TASK, "MA"): 55.0,
        (trials.PREDATOR_TABLE_TASK, "DAMA"): 80.0,
        (trials.PREDATOR_TABLE_TASK, "DA"): 60.0,
    }
    out = tmp_path / "docs" / "data" / "reproduction" / "fig4"
    out.mkdir(parents=True)
    for t in trials.trials("fig4"):
        key = (t.labels["task"], t.labels["variant"])
        if key in level and t.seed < 3:
            rec = _fake_record(t, 0.0)
            rec["final_eval"]["agent_returns"] = {"adversary_0": {"mean": level[key] + t.seed, "std": 1.0}}
            rec["final_eval"]["touches_per_episode"] = {"mean": level[key] / 10, "std": 0.1}
            rec["curve"] = [
                {"env_steps": s, "eval_touches_per_episode": level[key] / 10 * s / 585_000 + t.seed}
                for s in (65_000, 130_000, 200_000, 585_000)
            ]
            (out / f"{t.name}.json").write_text(json.dumps(rec))
    page = report.report(root=tmp_path).read_text()
    # DA: touches 7 * s / 585k + seed (0, 1, 2: +1 on average), the last evaluation at or before each column
    assert "| predator-prey | DA | 3 | 1.78 | 2.56 | 2.56 | 3.39 | 3.39 | 3.39 | 8.00 | 7.00 |" in page
    assert "### Why the centralized predators trail: critics without the prey (an ablation)" in page
    rows = [line for line in page.splitlines() if "| predator_return" in line and trials.PREDATOR_CRITIC_TASK in line]
    verdicts = [line.rsplit("|", 2)[-2].strip() for line in rows]
    assert verdicts == ["**holds**", "**does not hold**", "**holds**", "**holds**"], rows
    # The findings in words: touches at 195k (the 130k evaluation: level / 10 * 130 / 585 + 1 on average),
    # the predators' returns (level + 1 on average) and the ablation's verdicts.
    assert "greedy touches at 195k env steps: DAMA 1.67, MA 2.00, against DA 2.56 and DDPG 2.11)" in page
    assert (
        "they end at a predator return of 61.00 (DAMA) and 41.00 (MA), against 31.00 and 46.00 with the prey "
        "(better without it: holds, does not hold), and DA's 71.00 and DDPG's 51.00 (better than DAMA and MA "
        "without the prey: holds, holds)" in page
    )
    assert "### Why the centralized predators trail: the other agents' current actions in the actor loss" in page
    assert (
        "the centralized predators end at a predator return of 76.00 (DAMA) and 56.00 (MA), against 31.00 and "
        "46.00 with the replayed actions (better: holds, holds); DA's 71.00 and DDPG's 51.00 against them: "
        "does not hold, does not hold" in page
    )
    assert "So the replayed actions are part of why the centralized critics' predators trail." in page
    assert (
        "The paper table's settings (the predators at gamma 0.99 and 2x128) put DAMA above DA: predator "
        "return DA 61.00, DAMA 81.00 (DAMA > DA: holds). "
    ) in page


def test_report_reads_the_gradient_noise_experiment(tmp_path):
    """experiments/predator_gradient_noise.py's JSON: a table per variant, and by the verdict rule whether
    each decentralized variant's SNR is above its centralized twin's (here: DA above DAMA at the last point),
    the verdicts corrected in the family of the comparisons the findings make (rendered until it settles)."""

    def findings(root):
        return settled(lambda family: gradient_noise.findings(root, family))

    assert findings(tmp_path) == []
    snr = {"DAMA": (1.0, 0.5), "MA": (1.0, 1.0), "DA": (1.1, 3.0), "DDPG": (1.2, 2.0)}
    runs = [
        {
            "variant": v,
            "seed": seed,
            "at": [65_000, 195_000],
            "points": [
                {"env_steps": a, "snr": x + 0.1 * seed, "mean_cosine": 0.5, "grad_norm": 0.01}
                for a, x in zip((65_000, 195_000), snr[v])
            ],
        }
        for v in snr
        for seed in range(3)
    ]
    path = tmp_path / gradient_noise.GRADIENT_NOISE
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"batches": 64, "runs": runs}))
    lines = findings(tmp_path)
    # Every cell's seeds spread by 0.1 (sd 0.1): at 65k DA - DAMA = 0.1 (Welch p 0.29) and DDPG - MA = 0.2 (p 0.07),
    # at 195k 2.5 and 1.0 (p < 0.001, below 0.05 after Holm's factor of at most 4).
    assert (
        "DA's SNR above DAMA's: inconclusive at 65k, holds at 195k; DDPG's SNR above MA's: inconclusive at 65k, "
        "holds at 195k; so the centralized critics' noisier actor gradient is one reason"
    ) in lines[0]
    da = [[x + 0.1 * seed for seed in range(3)] for x in snr["DA"]]
    assert f"| DA | 3 | {t95(da[0])} | {t95(da[1])} | {t95([0.01] * 3, 1000)} |" in lines
    assert f"| DA | 3 | {t95(da[0])} |" == "| DA | 3 | 1.20 [0.95, 1.45] (n=3) |"  # 1.2 +- 4.30 * 0.1 / sqrt(3)
    runs = [r for r in runs if r["variant"] != "DDPG" or r["seed"] == 0]  # DDPG: one seed, no verdict
    runs = [
        {**r, "points": [r["points"][0], {**r["points"][1], "snr": 0.6}]} if r["variant"] == "DA" else r for r in runs
    ]
    path.write_text(json.dumps({"batches": 64, "runs": runs}))
    lines = findings(tmp_path)
    assert "DDPG's SNR above MA's: pending at 65k, pending at 195k" in lines[0]
    assert "noise of the actor gradient does not tell them apart at these seeds" in lines[0]
    runs = [
        {**r, "points": [r["points"][0], {**r["points"][1], "snr": 3.0 + 0.1 * r["seed"]}]}
        if r["variant"] == "DA"
        else r
        for r in runs
    ]  # DA above DAMA again at 195k, DDPG still pending
    path.write_text(json.dumps({"batches": 64, "runs": runs}))
    assert (
        "noise of the actor gradient tells them apart only where DA's SNR is above DAMA's at 195k, and it is not shown"
    ) in findings(tmp_path)[0]


def test_report_reads_the_critic_fit_of_the_gradient_noise_experiment(tmp_path):
    """The same JSON's critic fit: held-out fraction unexplained per variant and point, and by the verdict
    rule (lower is better) whether each decentralized critic fits better than its centralized twin's;
    runs recorded without the fit give no fit table, and the SNR paragraph then names what is left. The
    comparisons (SNR and fit) are one family, corrected together (rendered until it settles)."""

    def findings(root):
        return settled(lambda family: gradient_noise.findings(root, family))

    def runs(held: dict) -> list[dict]:
        return [
            {
                "variant": v,
                "seed": seed,
                "at": [65_000, 195_000],
                "points": [
                    {
                        "env_steps": a,
                        "snr": 1.0 + 0.1 * seed,
                        "mean_cosine": 0.5,
                        "grad_norm": 0.01,
                        **(
                            {}
                            if x is None
                            else {"heldout_unexplained": x + 0.01 * seed, "train_unexplained": 0.1 + 0.01 * seed}
                        ),
                    }
                    for a, x in zip((65_000, 195_000), held[v])
                ],
            }
            for v in held
            for seed in range(3)
        ]

    path = tmp_path / gradient_noise.GRADIENT_NOISE
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"batches": 64, "runs": runs({v: (None, None) for v in trials.VARIANTS})}))
    lines = findings(tmp_path)
    assert not any("critic fit" in line for line in lines)
    assert "or a harder regression on three times the input." in lines[0]
    path.write_text(
        json.dumps(
            {"batches": 64, "runs": runs({"DAMA": (0.5, 0.6), "MA": (0.5, 0.5), "DA": (0.5, 0.3), "DDPG": (0.2, 0.4)})}
        )
    )
    lines = findings(tmp_path)
    assert "or a harder regression" not in lines[0]
    (fit,) = [line for line in lines if line.startswith("**The predators' critic fit**")]
    assert (
        "on the held-out episodes: DA's critic fits better than DAMA's: inconclusive at 65k, holds at 195k; "
        "DDPG's critic fits better than MA's: holds at 65k, holds at 195k; on replay: DA's critic fits better "
        "than DAMA's: inconclusive at 65k, inconclusive at 195k"
    ) in fit
    assert "so the centralized critics fit the predators' values worse on episodes they were not trained on" in fit
    held = [[x + 0.01 * seed for seed in range(3)] for x in (0.5, 0.3)]  # DA's, at 65k and 195k
    replay = [0.1 + 0.01 * seed for seed in range(3)]
    assert f"| DA | 3 | {t95(held[0])} | {t95(held[1])} | {t95(replay)} | {t95(replay)} |" in lines
    assert t95(replay) == "0.11 [0.09, 0.13] (n=3)"  # 0.11 +- 4.30 * 0.01 / sqrt(3)
    path.write_text(
        json.dumps(
            {"batches": 64, "runs": runs({"DAMA": (0.5, 0.2), "MA": (0.5, 0.5), "DA": (0.5, 0.3), "DDPG": (0.5, 0.5)})}
        )
    )
    (fit,) = [line for line in findings(tmp_path) if "critic fit" in line]
    assert "held-out episodes: DA's critic fits better than DAMA's: inconclusive at 65k, does not hold at 195k" in fit
    assert (
        "so on held-out episodes the centralized critics fit at least as well, and a harder regression is not why"
        in fit
    )
    runs_ = runs({"DAMA": (0.5, 0.5), "MA": (0.5, 0.5), "DA": (0.5, 0.5), "DDPG": (0.5, 0.5)})
    for r in runs_:  # the same held-out fit; on replay DA fits better than DAMA at 195k
        r["points"][1]["train_unexplained"] = (0.6 if r["variant"] == "DAMA" else 0.3) + 0.01 * r["seed"]
    path.write_text(json.dumps({"batches": 64, "runs": runs_}))
    (fit,) = [line for line in findings(tmp_path) if "critic fit" in line]
    assert (
        "so on held-out episodes the critics' fit does not tell the centralized and the decentralized ones apart "
        "at these seeds (on their own replay, DA's critic fits better than DAMA's at 195k: "
    ) in fit


def test_fig5_short_delays_say_why_ma_keeps_up():
    """Navigation at dt 0.1: MA's return is -10 at k=0..2 (the delay costs it nothing), DAMA's -14 at k=1 and
    k=2 and behind MA at every point along training at k=2 only: one finding for the panel, with the
    verdicts, and a learning row per cell (k=0 once, as both variants' run)."""

    def record(k, variant, final, evals, seed):
        steps = [25_000 * (i + 1) for i in range(len(evals))]  # evaluations at 25k..100k of 100k env steps
        return {
            "trial": {"labels": {"task": "navigation", "dt": 0.1, "k": k, "variant": variant}},
            "seed": seed,
            "env_steps": 100_000,
            "curve": [{"env_steps": s, "eval_return": e} for s, e in zip(steps, evals)],
            "final_eval": {"team_return": {"mean": final + 0.1 * seed}},
        }

    records = [
        r
        for seed in range(3)
        for r in (
            record(0, "DAMA", -10.0, [-30, -20, -15, -10], seed),
            record(1, "MA", -10.0, [-30, -20, -15, -10], seed),
            record(2, "MA", -10.0, [-30, -20, -15, -10], seed),
            record(1, "DAMA", -14.0, [-25, -21, -16, -14], seed),
            record(2, "DAMA", -14.0, [-35, -25, -20, -14], seed),
        )
    ]
    lines = fig5.short_delays(report.Cells(records))
    (finding,) = [line for line in lines if line.startswith("**")]
    assert finding.startswith(
        "**navigation, dt 0.1 s: MA ends above DAMA at k=1, 2.** MA's greedy return at k=0 and "
        "there: -9.90, -9.90, -9.90 (k=0 > k=1 MA: inconclusive; k=0 > k=2 MA: inconclusive): "
        "so this much delay costs the delay-unaware policy no return"
    )
    assert "(k=1: -13.90 against -9.90, k=2: -13.90 against -9.90)" in finding
    assert finding.endswith("MA is ahead at every point along training at k=2 (the seed means below).")
    rows = [line for line in lines if line.startswith("| navigation")]
    assert rows[0] == "| navigation | 0.1 | 0 | both | 3 | -30.00 | -20.00 | -15.00 | -10.00 | -9.90 |"
    assert rows[1] == "| navigation | 0.1 | 1 | DAMA | 3 | -25.00 | -21.00 | -16.00 | -14.00 | -13.90 |"
    assert len(rows) == 5
    assert not [line for line in fig5.short_delays(report.Cells(records[:2] + records[3:4])) if "**" in line]


def test_report_fig5_and_intersection_sections_from_result_files(tmp_path):
    """Fig. 5: DAMA's return falls with k by 1 per step and MA's by 3 (so DAMA > MA from k=1 on, the
    exception row does not hold, k=0 > k=10 holds, the gap grows), each cell's seeds 0.2 apart; the
    intersection: DAMA succeeds about 90%, MA about 30%, and every MA run fails. The p-values are Holm-
    corrected in each section's families (Fig. 5: the 28 claims and 4 gap growths; the intersection: 12
    claims, and our 6 failed-run hypotheses)."""
    for campaign, value in (
        ("fig5", lambda t: -10.0 - (1 if t.labels["variant"] == "DAMA" else 3) * t.labels["k"] + 0.2 * t.seed),
        ("intersection", lambda t: 0.9 if t.labels["variant"] == "DAMA" else 0.3),
    ):
        out = tmp_path / "docs" / "data" / "reproduction" / campaign
        out.mkdir(parents=True)
        for t in (t for t in trials.trials(campaign) if campaign != "fig5" or t.seed < 3):  # Fig. 5 at 3 of 5 seeds
            rec = _fake_record(t, value(t), env_steps=150_000)
            if campaign == "intersection":
                s = value(t) + 0.01 * t.seed
                rec["final_eval"].update(
                    {
                        "success_rate": {"mean": s, "std": 0.0},
                        "crash_rate": {"mean": 1 - s, "std": 0.0},
                        "stuck_rate": {"mean": 0.0, "std": 0.0},
                    }
                )
            (out / f"{t.name}.json").write_text(json.dumps(rec))
    page = report.report(root=tmp_path).read_text()
    assert "| fig5 | 220 | 132 |" in page and "| intersection | 50 | 50 |" in page
    fig5 = page.split("## Fig. 5", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in fig5.splitlines() if line.startswith('| "')]
    assert len(rows) == 4 * (5 + 2)  # per panel: DAMA vs MA at k=1..10, and k=0 vs k=10 for each
    exception = [line for line in rows if line.startswith(f"| {paper.FIG5_EXCEPTION}")]
    assert len(exception) == 1 and "navigation, dt 0.1 s, k=1" in exception[0] and "**does not hold**" in exception[0]
    assert all("**holds**" in line for line in rows if line not in exception)
    seeds = [0.2 * seed for seed in range(3)]  # each cell's seeds: its level + 0, 0.2, 0.4 (sd 0.2)
    assert f"| navigation | 0.2 | 0 | DAMA | {t95([-10.0 + x for x in seeds])} |" in fig5  # k=0: one run of both
    # DAMA - MA at k=1 is 2 with se = sqrt(2 * 0.04 / 3) on Welch's 4 df: the smallest difference of the 32
    # comparisons, so its p is among the 4 largest (the four panels' k=1 rows, equal) and Holm multiplies it by 4.
    p = 2 * scipy.stats.t.sf(2.0 / np.sqrt(2 * 0.04 / 3), 4)
    assert exception[0].endswith(f"| Welch t | {p_text(p)} | {p_text(4 * p)} | **does not hold** |")
    assert "Families of this section, each corrected together (Holm): the paper's claims: 32 comparisons." in fig5
    # The gap DAMA - MA is 2k: 2 at k=1, 20 at k=10, each with Welch's interval of two cells of sd 0.2 (4 df);
    # its growth 18 > 0 with the interval of four cells (se = sqrt(4 * 0.04 / 3), Satterthwaite's df = 8).
    ks = (1, 2, 4, 7, 10)
    gaps = [
        scipy.stats.ttest_ind([-10 - k + x for x in seeds], [-10 - 3 * k + x for x in seeds], equal_var=False)
        for k in ks
    ]
    se = np.sqrt(4 * 0.04 / 3)
    half, p = scipy.stats.t.ppf(0.975, 8) * se, 2 * scipy.stats.t.sf(18 / se, 8)
    assert p < 1e-9  # corrected at most 32 times as large: still far below 0.05
    row = (
        "| navigation | 0.1 | "
        + " | ".join(
            f"{2 * k:.2f} [{g.confidence_interval().low:.2f}, {g.confidence_interval().high:.2f}] (n=3)"
            for k, g in zip(ks, gaps)
        )
        + f" | 18.00 [{18 - half:.2f}, {18 + half:.2f}] (n=3) | {p_text(p)} | "
    )
    assert row in fig5
    corrected = float(fig5.split(row, 1)[1].split(" |", 1)[0])
    # printed to one significant digit: between p and 32 p up to that rounding
    assert p / 2 <= corrected <= 32 * p * 1.5 and fig5.split(row, 1)[1].split("\n", 1)[0].endswith("**holds** |")
    assert (tmp_path / "docs" / "img" / "reproduction" / "fig5.png").is_file()
    inter = page.split("## The unsignalized intersection", 1)[1].split("\n## ", 1)[0]
    assert "over the 12 comparisons of the table below): 12 hold." in inter
    assert intersection.INT_SETTINGS in inter
    assert "`twin_q: false`" in intersection.INT_SETTINGS  # what "paper" rows are
    success = [0.9 + 0.01 * seed for seed in range(5)]
    assert f"| TD3 extension | 0.8 | DAMA | {t95(success)} | {t95([1 - x for x in success])} |" in inter
    # per seed, in %: seed s succeeds 90 + s (DAMA) or 30 + s (MA) of the 100 test episodes
    assert (
        "| TD3 extension | 0.8 | DAMA | 90 / 91 / 92 / 93 / 94 | 10 / 9 / 8 / 7 / 6 | 0 / 0 / 0 / 0 / 0 | "
        "0, 1, 2, 3, 4 |" in inter
    )
    assert "| paper (single critics) | 0.4 | MA | 30 / 31 / 32 / 33 / 34 |" in inter
    # every MA run fails (success below 50%), no DAMA run does: the failed-run rows hold, with counts
    failed = [line for line in inter.splitlines() if line.startswith("| delay-aware runs fail less often |")]
    assert len(failed) == 6 and all("**holds**" in line for line in failed)
    # the exact binomial intervals of 0 of 20 and 30 of 30, not the bootstrap's [0, 0] and [1, 1], and Fisher's
    # exact test: of the ways the 30 failed runs fall among the 50, only the observed one (none among DAMA's 20)
    # is as unlikely, p = 1 / C(50, 20); the smallest of the 6 p-values of our hypotheses, so Holm's factor is 6.
    p = 1 / math.comb(50, 20)
    assert (
        "| every algorithm, 0.4 and 0.8 s | failed_run (lower is better) | DAMA | 0.00 [0.00, 0.17] (n=20) | "
        f"MA | 1.00 [0.88, 1.00] (n=30) | -1.00 | Fisher exact | {p_text(p)} | {p_text(6 * p)} | **holds** |"
    ) in inter
    # 0 of 10 against 10 of 10: the observed table and the reverse one (all 10 among A's), p = 2 / C(20, 10); three
    # rows have it, the largest p of the 6 (the others: 0 of 10 against 15 of 15, 1 / C(25, 10), and 1 / C(50, 20)),
    # so Holm gives them 3 p.
    p = 2 / math.comb(20, 10)
    paper_row = next(line for line in failed if "| paper (single critics), 0.4 and 0.8 s |" in line)
    assert paper_row.endswith(f"| -1.00 | Fisher exact | {p_text(p)} | {p_text(3 * p)} | **holds** |")
    assert "every algorithm, 0.4 and 0.8 s: 0 of 20 against 30 of 30." in inter
    assert "paper (single critics), 0.4 and 0.8 s: 0 of 10 against 10 of 10;" in inter
    assert (
        "Families of this section, each corrected together (Holm): the paper's claims: 12 comparisons; "
        "our hypotheses: 6 comparisons." in inter
    )


def test_report_dama_ppo_section_judges_the_variants_and_compares_with_dama_ddpg(tmp_path):
    """DAMA-PPO's campaign: DAMA-PPO -50, DA-PPO -54, MA-PPO -58 at the budget (seeds 0.2 apart), each
    curve 10 lower at its start and rising linearly, 1 s of training per 1,000 env steps; DAMA-DDPG's Fig. 5
    runs of the same cells flat at -55 to 626,600 env steps at 0.5 s per 1,000. So DAMA-PPO beats both
    ablations and DAMA-DDPG at each one's budget, and loses to it at equal env steps and equal wall time."""
    budget = dama_ppo.budget()
    level = {"DAMA-PPO": -50.0, "MA-PPO": -58.0, "DA-PPO": -54.0}

    def ppo_curve(end: float, seed: int, steps: int) -> list[dict]:
        at = range(32_000, steps + 1, 32_000)
        return [
            {"env_steps": s, "wall_s": s / 1000, "eval_return": end + 0.2 * seed - 10 * (1 - s / steps)} for s in at
        ]

    base = tmp_path / "docs" / "data" / "reproduction"
    (base / "dama-ppo").mkdir(parents=True)
    (base / "fig5").mkdir(parents=True)
    for t in trials.trials("dama-ppo"):
        pilot = t.labels["run"] == "pilot"
        steps = trials.PPO_PILOT_STEPS if pilot else budget
        rec = _fake_record(t, level[t.labels["variant"]] + 0.2 * t.seed, env_steps=steps)
        rec["curve"] = ppo_curve(level[t.labels["variant"]], t.seed, steps)
        rec["experiment"] = records.experiment_of(t)
        (base / "dama-ppo" / f"{t.name}.json").write_text(json.dumps(rec))
    ddpg = [
        t for t in trials.trials("fig5") if t.labels == {"task": "navigation", "dt": 0.2, "variant": "DAMA", "k": 4}
    ]
    ddpg += [
        t for t in trials.trials("fig5") if t.labels == {"task": "navigation", "dt": 0.2, "variant": "DAMA", "k": 1}
    ]
    assert len(ddpg) == 10
    for t in ddpg:
        rec = _fake_record(t, -55.0 + 0.2 * t.seed, env_steps=626_600)
        rec["curve"] = [
            {"env_steps": s, "wall_s": s / 2000, "eval_return": -55.0 + 0.2 * t.seed}
            for s in range(65_000, 585_001, 65_000)
        ] + [{"env_steps": 626_600, "wall_s": 313.3}]
        (base / "fig5" / f"{t.name}.json").write_text(json.dumps(rec))
    random_policy = {"mean": -100.0}
    baselines = {t.name: {"team_return": random_policy} for t in trials.trials("dama-ppo")}
    (base / "random_policy.json").write_text(json.dumps({"dama-ppo": baselines}))
    page = report.report(root=tmp_path).read_text()
    section = page.split("## DAMA-PPO", 1)[1].split("\n## ", 1)[0]
    assert "| dama-ppo | 31 | 31 |" in page
    seeds = [0.2 * seed for seed in range(5)]
    assert sum(line.startswith("| ") and " | k=" in line and "**" in line for line in section.splitlines()) == 10
    for k in (1, 4):
        for quote, other in ((dama_ppo.AWARE, "MA-PPO"), (dama_ppo.CENTRAL, "DA-PPO")):
            line = next(v for v in section.splitlines() if v.startswith(f"| {quote} | k={k} |"))
            assert (
                f"| {t95([-50 + x for x in seeds])} |" in line
                and f"| {t95([level[other] + x for x in seeds])} |" in line
            )
            assert line.endswith("**holds** |")
        # equal env steps: DAMA-PPO's last evaluation at or before 626,600 (608,000), DAMA-DDPG's at 585,000
        ppo_steps = [-50 + x - 10 * (1 - 608_000 / budget) for x in seeds]
        line = next(v for v in section.splitlines() if v.startswith(f"| {dama_ppo.VS_DDPG} | k={k}, equal env steps |"))
        assert f"| {t95(ppo_steps)} |" in line and f"| {t95([-55 + x for x in seeds])} |" in line
        assert line.endswith("**does not hold** |")
        # equal wall time: at or before DAMA-DDPG's median 313.3 s: DAMA-PPO at 288,000 env steps (288 s)
        ppo_wall = [-50 + x - 10 * (1 - 288_000 / budget) for x in seeds]
        line = next(v for v in section.splitlines() if v.startswith(f"| {dama_ppo.VS_DDPG} | k={k}, equal wall time |"))
        assert f"| {t95(ppo_wall)} |" in line and line.endswith("**does not hold** |")
        line = next(
            v for v in section.splitlines() if v.startswith(f"| {dama_ppo.VS_DDPG} | k={k}, each one's budget |")
        )
        assert line.endswith("**holds** |")
    assert "Families of this section, each corrected together (Holm): our hypotheses: 10 comparisons." in section
    assert "- **does not hold**: k=4, equal env steps (team_return): DAMA-PPO > DAMA-DDPG;" in section
    # the aggregate view: every DAMA-PPO run above every ablation's in both tasks (k=1, k=4); normalized
    # by the random policy (-100) and DAMA-PPO's mean (-49.6): MA-PPO (42 + 0.2 seed) / 50.4
    view = next(v for v in section.splitlines() if v.startswith("**DAMA-PPO, navigation k=1 and k=4** (2 tasks"))
    assert "5 runs each): P(DAMA-PPO > MA-PPO) = 1.00 [1.00, 1.00]; P(DAMA-PPO > DA-PPO) = 1.00 [1.00, 1.00]." in view
    assert "DAMA-PPO 1.00 [1.00, 1.00]; MA-PPO 0.84 [0.84, 0.85]; DA-PPO 0.92 [0.92, 0.93]." in view
    assert (tmp_path / "docs" / "img" / "reproduction" / "profiles-dama-ppo-navigation-k-1-and-k-4.png").is_file()
    assert "DAMA-PPO's 5 runs took a median 1984 s to 2,000,000 env steps" in section
    assert "- k=4: equal env steps: each run's last evaluation at or before 626,600 env steps" in section
    assert "at or before 313 s of training (the median of DAMA-DDPG's 5 runs" in section
    assert f"**{budget / 1e6:g}M env steps**" in section and "Training took 33 min." in section  # the pilot: 2,000 s
    assert "| pilot | 4 | DAMA-PPO | -50.00 (n=1) |" in section
    assert (tmp_path / "docs" / "img" / "reproduction" / "dama_ppo.png").is_file()


def test_claims_in_words_name_what_tells_a_from_b():
    c = report.Claim(
        "q",
        "where",
        "team_return",
        {"task": "nav", "dt": 0.1, "k": 0},
        {"task": "nav", "dt": 0.1, "k": 10, "variant": "MA"},
    )
    assert report.claim_in_words(c) == "k=0 > k=10 MA"
    c = report.Claim(
        "q",
        "where",
        "crash_rate",
        {"delay_s": 0.8, "variant": "DAMA"},
        {"delay_s": 0.8, "variant": "MA"},
        higher_is_better=False,
    )
    assert report.claim_in_words(c) == "DAMA < MA"
    assert report.claim_in_words(report.Claim("q", "w", "success_rate", {"variant": "MA"}, 0.4, False)) == "MA < 0.4"
    # The row names whose predators: their variants print bare.
    c = report.Claim("q", "w", "prey_caught", {"k": 4, "predators": "DAMA"}, {"k": 4, "predators": "DDPG"})
    assert report.claim_in_words(c) == "DAMA > DDPG"


def test_a_cells_labels_print_bare_where_the_value_names_itself():
    assert label_text({"task": "navigation", "dt": 0.2, "k": 4, "variant": "DAMA"}) == "navigation dt=0.2 k=4 DAMA"
    assert label_text({"delay_s": 0.6, "predators": "DDPG", "prey": "DAMA"}) == "delay_s=0.6 predators=DDPG prey=DAMA"
    assert label_text({"measure": "equal env steps", "k": 1, "algorithm": "DAMA-PPO"}) == "equal env steps k=1 DAMA-PPO"
    # Only the keys asked for, in their order; ``bare`` labels without their key.
    labels = {"delay_s": 0.6, "predators": "DDPG", "prey": "DAMA"}
    assert label_text(labels, ["prey", "predators", "absent"], bare=("predators", "prey")) == "DAMA DDPG"
    assert label_text(labels, ["delay_s"], bare=("predators",)) == "delay_s=0.6"


# -- running: resume, result files, markers -----------------------------------------------------------
TINY_YAML = """\
# A tiny navigation run for the campaign tests.
tiny:
  env: damarl/mpe_spread
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 400}
  config:
    num_env_runners: 0
    env_config: {N: 2, max_cycles: 10}
    action_delay: 1
    num_envs_per_env_runner: 2
    min_sample_timesteps_per_iteration: 200
    num_steps_sampled_before_learning_starts: 100
    train_batch_size_per_learner: 32
    env_steps_per_update: 50
    evaluation_interval: 1
    evaluation_duration: 2
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
"""

TINY_PPO_YAML = """\
# A tiny DAMA-PPO navigation run: 35-step fragments of 10-step episodes (iterations end mid-episode).
tiny-ppo:
  env: damarl/mpe_spread
  run: DAMAPPO
  stop: {num_env_steps_sampled_lifetime: 350}
  config:
    num_env_runners: 0
    env_config: {N: 2, max_cycles: 10}
    action_delay: 1
    num_envs_per_env_runner: 2
    rollout_fragment_length: 35
    train_batch_size_per_learner: 70
    minibatch_size: 35
    num_epochs: 2
    evaluation_interval: 1
    evaluation_duration: 2
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
"""


@pytest.fixture
def tiny_campaign(tmp_path, monkeypatch):
    (tmp_path / "tuned_examples").mkdir()
    (tmp_path / "tuned_examples" / "tiny.yaml").write_text(TINY_YAML)
    (tmp_path / "tuned_examples" / "tiny_ppo.yaml").write_text(TINY_PPO_YAML)
    defined = [
        Trial("tiny", f"tiny-s{s}", "tuned_examples/tiny.yaml", "tiny", {"variant": "DAMA"}, {"seed": s})
        for s in (0, 1)
    ]
    monkeypatch.setitem(trials.CAMPAIGNS, "tiny", lambda: list(defined))
    monkeypatch.setattr(training, "FINAL_EVAL_EPISODES", 3)  # the in-process path; the children use 100
    return tmp_path, defined


def test_the_curve_records_the_policies_mean_entropy_where_the_learners_report_one():
    ppo = {"learners": {"a": {"entropy": 1.0, "vf_loss": 3.0}, "b": {"entropy": 2.5}, "__all_modules__": {"x": 1}}}
    assert training.policy_entropy(ppo) == 1.75
    assert training.policy_entropy({"learners": {"a": {"critic_loss": 1.0}}}) is None  # DAMA-DDPG reports none
    assert training.policy_entropy({}) is None


def test_run_writes_one_result_per_trial_and_resumes(tiny_campaign):
    root, defined = tiny_campaign
    logs = []
    assert scheduler.run("tiny", jobs=2, root=root, log=logs.append) == 0
    paths = [records.result_path(t, root) for t in defined]
    assert all(p.is_file() for p in paths), logs
    rec = json.loads(paths[0].read_text())
    assert rec["schema"] == records.SCHEMA and rec["seed"] == 0 and rec["trial"]["name"] == "tiny-s0"
    assert rec["env_steps"] >= 400 and rec["experiment"]["config"]["seed"] == 0
    assert rec["final_eval"]["episodes"] == trials.FINAL_EVAL_EPISODES
    assert rec["final_eval"]["seed"] == trials.FINAL_EVAL_SEED
    assert "mean" in rec["final_eval"]["team_return"] and rec["curve"][-1]["env_steps"] == rec["env_steps"]
    assert any("eval_return" in row for row in rec["curve"])
    assert rec["git"]["commit"] is None or len(rec["git"]["commit"]) == 40  # tmp root: not a git checkout
    assert rec["wall_s"] > 0 and rec["machine"]["cpus"]
    assert rec["checkpoint"] == "results/campaign/tiny/tiny-s0/checkpoint"  # no absolute path of this machine
    assert rec["machine"]["cpu"] and rec["machine"]["torch_cpu_capability"]  # what the rounding depends on
    # The same seed gives the same run.
    other = json.loads(paths[1].read_text())
    assert rec["final_eval"]["team_return"] != other["final_eval"]["team_return"]

    # A second run skips the finished trials; a missing result is run again, alone.
    mtime = paths[1].stat().st_mtime
    logs.clear()
    assert scheduler.run("tiny", jobs=2, root=root, log=logs.append) == 0
    assert logs == ["campaign tiny: 0 trial(s) to run, 2 at a time"]
    paths[0].unlink()
    st = status.status("tiny", root)  # the missing trial will take what the finished one took
    assert st["pending"] == 1 and st["remaining_trial_s"] == pytest.approx(other["wall_s"], abs=0.1)
    assert scheduler.run("tiny", jobs=1, root=root, log=logs.append) == 0
    again = json.loads(paths[0].read_text())
    assert again["final_eval"]["team_return"] == rec["final_eval"]["team_return"]  # seeded: reproducible
    assert paths[1].stat().st_mtime == mtime
    assert status.status("tiny", root) | {"cells": None} == {
        "campaign": "tiny",
        "cells": None,
        "finished": 2,
        "running": 0,
        "pending": 0,
        "resumable": 0,
        "mean_trial_wall_s": pytest.approx((again["wall_s"] + other["wall_s"]) / 2, abs=0.1),
        "remaining_trial_s": 0,
    }


def test_status_estimates_the_time_left_from_finished_trials_of_the_same_experiment(tmp_path, monkeypatch):
    defined = [
        Trial("est", f"{e}-s{s}", "x.yaml", e, {"task": e}, {"seed": s})
        for e in ("slow", "fast", "new")
        for s in (0, 1, 2)
    ]
    monkeypatch.setitem(trials.CAMPAIGNS, "est", lambda: list(defined))
    assert status.status("est", tmp_path)["remaining_trial_s"] is None  # nothing to go by yet
    for name, wall in {"slow-s0": 300.0, "slow-s1": 500.0, "fast-s0": 100.0}.items():
        records.write_result(next(t for t in defined if t.name == name), {"wall_s": wall}, tmp_path)
    st = status.status("est", tmp_path)
    # slow-s2: 400 (its experiment's mean); fast-s1, fast-s2: 100 each; new-*: 300 each (the mean of all).
    assert st["mean_trial_wall_s"] == 300.0 and st["remaining_trial_s"] == 400 + 2 * 100 + 3 * 300
    # A resume point 250 s into new-s0 leaves 50 s of it; one 500 s into fast-s1 leaves nothing.
    for name, done in {"new-s0": 250.0, "fast-s1": 500.0}.items():
        records.write_json(
            records.work_dir(next(t for t in defined if t.name == name), tmp_path) / "resume" / "progress.json",
            {"wall_s": done, "curve": []},
        )
    st = status.status("est", tmp_path)
    assert st["resumable"] == 2 and st["cells"]["task=new"]["resumable"] == 1
    assert st["remaining_trial_s"] == 400 + 100 + 50 + 2 * 300


def test_running_markers_of_live_processes_block_stale_ones_do_not(tiny_campaign):
    root, defined = tiny_campaign
    marker = records.work_dir(defined[0], root) / "running.json"
    marker.parent.mkdir(parents=True)
    import socket

    marker.write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname()}))
    assert markers.is_running(defined[0], root)
    assert status.status("tiny", root)["running"] == 1
    marker.write_text(json.dumps({"pid": 2**22 + 12345, "host": socket.gethostname()}))  # no such process
    assert not markers.is_running(defined[0], root)


def test_a_failing_trial_is_reported_and_leaves_no_result(tiny_campaign, monkeypatch):
    root, defined = tiny_campaign
    broken = Trial("tiny", "broken", "tuned_examples/tiny.yaml", "tiny", {}, {"seed": 0, "gamma": 7})
    monkeypatch.setitem(trials.CAMPAIGNS, "tiny", lambda: [broken])
    logs = []
    assert scheduler.run("tiny", jobs=1, root=root, log=logs.append) == 1
    assert any(line.startswith("FAILED broken") for line in logs)
    assert not records.result_path(broken, root).exists()
    assert not (records.work_dir(broken, root) / "running.json").exists()


class Interrupted(Exception):
    """The stand-in for a stopped session in the resume test."""


@pytest.mark.parametrize(
    "file, experiment_name, steps",
    [("tiny.yaml", "tiny", 800), ("tiny_ppo.yaml", "tiny-ppo", 350)],
    ids=["dama-ddpg", "dama-ppo"],
)
def test_a_stopped_trial_resumes_from_its_resume_point_bit_for_bit(
    ray_session, tiny_campaign, monkeypatch, file, experiment_name, steps
):
    """A trial stopped after its third iteration (resume point: the second) and run again continues
    from the resume point: the same learning curve and final evaluation as a run that never stopped
    and saved no resume points (10-step episodes on 2 envs: the resume point is mid-episode); for
    DAMA-DDPG and for DAMA-PPO."""
    root, _ = tiny_campaign
    trial = Trial(
        "tiny",
        "long-s0",
        f"tuned_examples/{file}",
        experiment_name,
        {},
        {"seed": 0},
        stop={"num_env_steps_sampled_lifetime": steps},
    )
    experiment = records.experiment_of(trial, root)
    logs = []
    plain = training.run_trial(
        trial, experiment, tmp := root / "plain", own_ray=False, resume_every_s=None, log=logs.append
    )
    assert not (tmp / "resume").exists() and "resumed" not in plain

    reached, calls = training.reached, []

    def stops_at_the_third(result, stop):
        calls.append(1)
        if len(calls) == 3:
            raise Interrupted
        return reached(result, stop)

    monkeypatch.setattr(training, "reached", stops_at_the_third)
    wd = records.work_dir(trial, root)
    with pytest.raises(Interrupted):
        training.run_trial(trial, experiment, wd, own_ray=False, resume_every_s=0.0, log=logs.append)
    progress = json.loads((wd / "resume" / "progress.json").read_text())
    assert [row["iteration"] for row in progress["curve"]] == [1, 2]
    monkeypatch.setattr(training, "reached", reached)
    resumed = training.run_trial(trial, experiment, wd, own_ray=False, resume_every_s=0.0, log=logs.append)
    assert f"long-s0: resumed at {progress['curve'][-1]['env_steps']} env steps" in " ".join(logs)
    assert resumed["resumed"][0]["env_steps"] == progress["curve"][-1]["env_steps"]

    def without_times(curve):
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in curve]

    assert len(plain["curve"]) >= 4 and without_times(resumed["curve"]) == without_times(plain["curve"])
    assert resumed["final_eval"] == plain["final_eval"]
    assert not (wd / "checkpoint" / "algorithm_state.pkl").read_bytes().count(b"env_runner_envs")

    # A resume point of other code (or another trial definition) is not continued: from scratch.
    (wd / "resume" / "progress.json").write_text(json.dumps({**progress, "git": {"commit": "0" * 40, "dirty": False}}))
    logs.clear()
    assert resume.resume_point(trial, experiment, wd, records.git_state(root), logs.append) is None
    assert "not resuming from" in logs[0] and "training from scratch" in logs[0] and not (wd / "resume").exists()

    # Nor one saved under another PYTHONHASHSEED (RLlib's PPO samples in string-hash order).
    (wd / "resume").mkdir()
    (wd / "resume" / "progress.json").write_text(
        json.dumps({**progress, "git": records.git_state(root), "hash_seed": "12345"})
    )
    logs.clear()
    monkeypatch.setenv("PYTHONHASHSEED", "0")
    assert resume.resume_point(trial, experiment, wd, records.git_state(root), logs.append) is None
    assert "saved with PYTHONHASHSEED=12345, this process has 0" in logs[0]


def test_a_time_limit_starts_no_trial_that_would_not_end_in_time(tiny_campaign):
    root, defined = tiny_campaign
    records.write_result(defined[1], {"wall_s": 1200.0}, root)  # trials of this experiment take 20 min
    logs = []
    assert scheduler.run("tiny", jobs=1, root=root, time_limit_s=600, log=logs.append) == 0
    assert "not starting tiny-s0: it needs about 20 min, 10 min are left" in logs
    assert not records.result_path(defined[0], root).exists()
    with pytest.raises(ValueError, match=r"time_limit_s must be > 0 and is for local runs"):
        scheduler.run("tiny", root=root, time_limit_s=0)


def test_at_the_time_limit_running_trials_stop_with_their_resume_points(tiny_campaign, monkeypatch):
    """The run's time limit passes while a long trial trains: it is asked to stop (SIGTERM), stops
    after the iteration in progress with a resume point, and the next run continues it."""
    root, _ = tiny_campaign
    long = Trial(
        "tiny",
        "long-s0",
        "tuned_examples/tiny.yaml",
        "tiny",
        {},
        {"seed": 0},
        stop={"num_env_steps_sampled_lifetime": 10_000_000},
    )
    monkeypatch.setitem(trials.CAMPAIGNS, "tiny", lambda: [long])
    logs = []
    log = records.work_dir(long, root) / "log.txt"

    def started_training() -> bool:
        return log.exists() and '"iteration": 1,' in log.read_text()

    import threading

    passed = threading.Event()  # the time limit: it passes once the trial has trained an iteration
    monkeypatch.setattr(scheduler, "_clock", lambda: time.time() + (10**6 if passed.is_set() else 0))

    def pass_the_limit_once_it_trains():
        give_up = time.time() + 240
        while not started_training() and time.time() < give_up:
            time.sleep(0.5)
        passed.set()

    threading.Thread(target=pass_the_limit_once_it_trains, daemon=True).start()
    assert scheduler.run("tiny", jobs=1, root=root, time_limit_s=3600, resume_every_s=600, log=logs.append) == 0
    assert any(line.startswith("time limit: stopping long-s0") for line in logs), logs
    stopped = [line for line in logs if line.startswith("stopped long-s0 at ")]
    assert stopped and stopped[0].endswith("env steps: the next run continues it from its resume point"), logs
    progress = resume.resume_progress(long, root)
    assert progress["curve"] and not records.result_path(long, root).exists()
    assert "resume point saved" in log.read_text()
    assert status.status("tiny", root)["resumable"] == 1


def test_trials_wait_for_what_they_need(tiny_campaign, monkeypatch):
    root, defined = tiny_campaign
    needy = Trial("tiny", "needy", "tuned_examples/tiny.yaml", "tiny", {}, {"seed": 2}, needs=["missing"])
    missing = Trial("tiny", "missing", "tuned_examples/tiny.yaml", "tiny", {}, {"seed": 0, "gamma": 7})
    monkeypatch.setitem(trials.CAMPAIGNS, "tiny", lambda: [needy, missing])
    logs = []
    assert scheduler.run("tiny", jobs=2, root=root, log=logs.append) == 2  # the source fails: its user is skipped
    assert any(line.startswith("SKIPPED needy") for line in logs)
    assert not any(line.startswith("started needy") for line in logs)


def test_campaigns_run_one_after_another_within_one_time_limit(monkeypatch):
    """Each campaign gets what is left of the time limit when it begins; none begins once it has passed."""
    now, calls = [0.0], []

    def fake_run(campaign, *, time_limit_s=None, log=print, **kwargs):
        calls.append((campaign, time_limit_s, kwargs))
        now[0] += 400.0  # each campaign runs 400 s
        return 1 if campaign == "b" else 0

    monkeypatch.setattr(scheduler, "_clock", lambda: now[0])
    monkeypatch.setattr(scheduler, "run", fake_run)
    logs = []
    assert scheduler.run_campaigns(["a", "b", "c"], time_limit_s=1000, jobs=2, log=logs.append) == 1
    assert [(c, t) for c, t, _ in calls] == [("a", 1000), ("b", 600), ("c", 200)] and calls[0][2] == {"jobs": 2}
    calls.clear()
    assert scheduler.run_campaigns(["a", "b", "c", "d"], time_limit_s=700, log=logs.append) == 1
    assert [(c, t) for c, t, _ in calls] == [("a", 700), ("b", 300)]
    assert logs[-1] == "time limit: not starting campaigns c, d"
    calls.clear()
    assert scheduler.run_campaigns(["a", "c"], log=logs.append) == 0  # no limit: every campaign, unlimited
    assert [(c, t) for c, t, _ in calls] == [("a", None), ("c", None)]


# -- the command line -------------------------------------------------------------------------------
def test_campaign_cli_run_takes_several_campaigns(monkeypatch):
    seen = {}
    monkeypatch.setattr(scheduler, "run_campaigns", lambda names, **kw: seen.update(names=names, **kw) or 0)
    assert campaign_cli.main(["run", "intersection", "fig5", "--jobs", "2", "--time-limit", "90"]) == 0
    assert seen["names"] == ["intersection", "fig5"] and seen["time_limit_s"] == 5400 and seen["jobs"] == 2


def test_campaign_cli_errors(capsys):
    assert campaign_cli.main(["run", "fig9"]) == 2
    assert "unknown campaign 'fig9'" in capsys.readouterr().err
    assert campaign_cli.main(["run", "fig4", "fig9"]) == 2  # before any campaign runs
    assert "unknown campaign 'fig9'" in capsys.readouterr().err
    assert campaign_cli.main(["status", "fig9"]) == 2
    assert "unknown campaign 'fig9'" in capsys.readouterr().err
    assert campaign_cli.main(["run", "fig4", "--jobs", "0"]) == 2
    assert "--jobs must be >= 1" in capsys.readouterr().err
    assert campaign_cli.main(["run", "fig4", "--resume-every", "-5"]) == 2
    assert "--resume-every must be >= 0 seconds (0: no resume points), got -5.0" in capsys.readouterr().err
    assert campaign_cli.main(["run", "fig4", "--time-limit", "0"]) == 2
    assert "--time-limit must be > 0 minutes, got 0.0" in capsys.readouterr().err
    for flag, value, message in (  # values a bare range check lets through
        ("--time-limit", "nan", "--time-limit must be > 0 minutes, got nan"),
        ("--time-limit", "inf", "--time-limit must be > 0 minutes, got inf"),
        ("--resume-every", "nan", "--resume-every must be >= 0 seconds (0: no resume points), got nan"),
        ("--limit", "-1", "--limit must be >= 1 trials, got -1"),
        ("--limit", "0", "--limit must be >= 1 trials, got 0"),
    ):
        assert campaign_cli.main(["run", "fig4", flag, value]) == 2
        assert message in capsys.readouterr().err
    assert campaign_cli.main(["run", "fig4", "--time-limit", "30", "--address", "auto"]) == 2
    assert "--time-limit is for local runs" in capsys.readouterr().err
    assert campaign_cli.main(["status", "fig4"]) == 0
    assert "campaign fig4:" in capsys.readouterr().out


TINY_TAG_YAML = """\
# A tiny predator-prey run for the cross-play test.
tiny-tag:
  env: damarl/mpe_tag
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 300}
  config:
    num_env_runners: 0
    env_config: {num_adversaries: 1, num_good: 1, num_obstacles: 0, max_cycles: 10, dt: 0.2}
    action_delay_s: 0.2
    policy_mapping: {"adversary_*": predator, "agent_*": prey}
    num_envs_per_env_runner: 2
    min_sample_timesteps_per_iteration: 150
    num_steps_sampled_before_learning_starts: 100
    train_batch_size_per_learner: 32
    env_steps_per_update: 50
"""


def test_table2_crossplay_from_committed_modules(tmp_path, monkeypatch):
    from reproduction import crossplay

    (tmp_path / "tuned_examples").mkdir()
    (tmp_path / "tuned_examples" / "tag.yaml").write_text(TINY_TAG_YAML)
    defined = [
        Trial(
            "table2",
            f"tag-{v}-s0",
            "tuned_examples/tag.yaml",
            "tiny-tag",
            {"task": "predator-prey", "delay_s": 0.2, "variant": v},
            {**trials._variant(v), "seed": 0},
            keep_modules=["predator", "prey"],
        )
        for v in ("DAMA", "DDPG")
    ]
    monkeypatch.setitem(trials.CAMPAIGNS, "table2", lambda: list(defined))
    monkeypatch.setattr(crossplay, "CROSSPLAY_EPISODES", 2)
    assert scheduler.run("table2", jobs=2, root=tmp_path, log=lambda line: None) == 0
    for t in defined:
        for pid in ("predator", "prey"):
            assert (tmp_path / trials.kept_module("table2", t.name, pid) / "module_state.pkl").is_file()
    assert crossplay.crossplay_path(0.2, tmp_path).is_file()  # `run table2` plays it once the delay is complete
    crossplay.crossplay_path(0.2, tmp_path).unlink()
    shutil.rmtree(tmp_path / "results")  # the checkpoints are gone (another machine): the modules suffice
    written = crossplay.run_crossplay(tmp_path, log=lambda line: None, episodes=2, defined=defined)
    assert written == [crossplay.crossplay_path(0.2, tmp_path)]
    data = json.loads(written[0].read_text())
    assert [r["variant"] for r in data["runs"]] == ["DAMA", "DDPG"] and len(data["matrix"]) == 2
    assert all(c["metric"] == "touches_per_episode" for row in data["matrix"] for c in row)
    assert crossplay.run_crossplay(tmp_path, log=lambda line: None, episodes=2, defined=defined) == []  # done once
    more = defined + [
        dataclasses.replace(defined[0], name="tag-DAMA-s1", overrides={**defined[0].overrides, "seed": 1})
    ]
    records.write_result(more[-1], json.loads(records.result_path(defined[0], tmp_path).read_text()), tmp_path)
    shutil.copytree(
        tmp_path / trials.kept_module("table2", defined[0].name, ""),
        tmp_path / trials.kept_module("table2", more[-1].name, ""),
    )
    assert crossplay.run_crossplay(tmp_path, log=lambda line: None, episodes=2, defined=more) == [
        written[0]
    ]  # a seed added: played again
    assert [r["trial"] for r in json.loads(written[0].read_text())["runs"]] == [t.name for t in more]
    assert crossplay.run_crossplay(tmp_path, log=lambda line: None, episodes=2, defined=defined) == [written[0]]
    pairs = report.Cells(crossplay.pair_records(tmp_path))
    assert len(pairs.values("touches_per_episode", delay_s=0.2)) == 4
    lines = table2.tables(pairs)
    assert any(line.startswith("| DDPG | ") and "/ 9.1 ± 1.9" in line for line in lines)
    assert [r["trial"]["name"] for r in report.load_results("table2", tmp_path)] == [t.name for t in defined]
    page = report.report(root=tmp_path).read_text()  # the cross-play files beside the results are not trials
    assert "Touches per episode at 0.2 s" in page and "| table2 | 2 | 2 |" in page


def test_table2_scale_compares_every_cell_with_the_papers():
    """Ours at a tenth of the paper's numbers at 0.2 s (ratio 10, same order); 0.4 s in reverse order
    at the same scale; 0.6 s with a cell missing: no row."""
    variants = ("DAMA", "MA", "DA", "DDPG")
    records = []
    for d in (0.2, 0.4, 0.6):
        quoted = {(prey, pred): paper.TABLE2[d][prey][pred][0] for prey in variants for pred in variants}
        flipped = dict(zip(sorted(quoted, key=quoted.get), sorted(quoted.values(), reverse=True)))
        for (prey, pred), v in quoted.items():
            if d == 0.6 and (prey, pred) == ("DA", "DA"):
                continue
            ours = (flipped[(prey, pred)] if d == 0.4 else v) / 10
            records += [
                {
                    "trial": {"labels": {"delay_s": d, "predators": pred, "prey": prey}},
                    "final_eval": {"touches_per_episode": {"mean": ours + e}},
                }
                for e in (-0.01, 0.01)
            ]
    lines = table2.scale(report.Cells(records))
    rows = [line for line in lines if line.startswith("| 0.")]
    assert rows[0] == "| 0.2 | 0.81 to 1.70 | 8.1 to 17.0 | 10.0 (10.0 to 10.0) | 1.00 |"
    assert rows[1].startswith("| 0.4 | 0.73 to 1.76 | 7.3 to 17.6 |") and rows[1].endswith(" | -1.00 |")
    assert len(rows) == 2
    assert table2.scale(report.Cells([])) == []
    words = table2.findings(report.Cells(records))[1]
    assert (
        "are at 0.2 s, DAMA's against every prey, and the DDPG predators touch least against the DAMA prey; at 0.4 s, "
    ) in words and "at 0.6 s" not in words
    assert list(table2._ranks([3.0, 1.0, 3.0, 2.0])) == [3.5, 1.0, 3.5, 2.0]


@pytest.mark.ray
def test_on_a_ray_cluster_trials_get_the_modules_they_start_from_and_send_back_the_kept_ones(
    ray_session, tmp_path, monkeypatch
):
    """`run --address`: each trial is a Ray task on any node. The driver sends the modules a trial
    starts from (fig4's frozen prey) and writes the result and the kept modules the worker sends
    back; the frozen prey plays with the source's weights, bit for bit."""
    import pickle

    (tmp_path / "tuned_examples").mkdir()
    (tmp_path / "tuned_examples" / "tag.yaml").write_text(TINY_TAG_YAML)
    source = Trial(
        "tiny",
        "prey-source",
        "tuned_examples/tag.yaml",
        "tiny-tag",
        {"variant": "DDPG"},
        {**trials._variant("DDPG"), "seed": 0},
        keep_modules=["prey"],
    )
    predators = Trial(
        "tiny",
        "predators",
        "tuned_examples/tag.yaml",
        "tiny-tag",
        {"variant": "DAMA"},
        {
            "seed": 1,
            "policies_to_train": ["predator"],
            "aware": {"predator": True, "prey": False},
            "policy_overrides": {"prey": {"centralized_critic": False}},
            "load_policies": {"prey": trials.kept_module("tiny", "prey-source", "prey")},
        },
        needs=["prey-source"],
    )
    broken = Trial("tiny", "broken", "tuned_examples/tag.yaml", "tiny-tag", {}, {"seed": 0, "gamma": 7})
    monkeypatch.setitem(trials.CAMPAIGNS, "tiny", lambda: [predators, source, broken])
    held, claim = [], markers.claim
    monkeypatch.setattr(scheduler, "claim", lambda t, r, pid: held.append((t.name, pid)) or claim(t, r, pid))
    written, portable = {}, records.portable_paths  # the records as the workers returned them
    monkeypatch.setattr(
        records, "portable_paths", lambda rec, root: portable(written.setdefault(rec["trial"]["name"], rec), root)
    )
    logs = []
    assert scheduler.run("tiny", jobs=2, address="auto", root=tmp_path, log=logs.append) == 1, logs
    assert logs[0] == "campaign tiny: 3 trial(s) to run, 2 at a time on the Ray cluster at auto"
    failure = next(line for line in logs if line.startswith("FAILED"))  # the cause, not Ray's task header
    assert failure.startswith("FAILED broken: ValueError: ") and "gamma" in failure, failure
    assert not records.result_path(broken, tmp_path).exists()
    assert sorted(held) == [(name, os.getpid()) for name in ("broken", "predators", "prey-source")]
    assert not list((tmp_path / "results").rglob("running.json"))  # the driver held each trial while it ran
    kept = tmp_path / trials.kept_module("tiny", "prey-source", "prey")
    assert (kept / "module_state.pkl").is_file() and not (kept.parent / "_").exists()
    record = json.loads(records.result_path(predators, tmp_path).read_text())
    assert (
        record["experiment"]
        == portable(  # the driver's paths, not the worker's
            {"experiment": records.experiment_of(predators, tmp_path)}, tmp_path
        )["experiment"]
    )
    assert record["experiment"]["config"]["load_policies"] == {
        "prey": trials.kept_module("tiny", "prey-source", "prey")
    }
    assert record["checkpoint"] is None  # a worker's temporary directory: not recorded
    played = (
        Path(written["predators"]["checkpoint"])
        / "learner_group"
        / "learner"
        / "rl_module"
        / "prey"
        / "module_state.pkl"
    )
    source_weights, played_weights = (pickle.loads(p.read_bytes()) for p in (kept / "module_state.pkl", played))
    assert source_weights.keys() == played_weights.keys()
    for name, value in source_weights.items():
        np.testing.assert_array_equal(np.asarray(played_weights[name]), np.asarray(value), err_msg=name)


def test_a_cluster_worker_loads_the_modules_the_driver_sent_not_the_drivers_paths(tmp_path):
    module = tmp_path / "driver" / "prey"
    module.mkdir(parents=True)
    weights = pickle.dumps({"weights": [1.0, 2.0]})  # a whole pickle: load_policies checks the files
    (module / "module_state.pkl").write_bytes(weights)
    experiment = {"config": {"load_policies": {"prey": str(module)}, "gamma": 0.9}}
    packed = packing.loaded_modules(experiment)
    on_worker = packing.with_loaded_modules(experiment, packed, tmp_path / "worker")
    assert on_worker == {"config": {"load_policies": {"prey": str(tmp_path / "worker" / "prey")}, "gamma": 0.9}}
    assert (tmp_path / "worker" / "prey" / "module_state.pkl").read_bytes() == weights
    assert experiment["config"]["load_policies"] == {"prey": str(module)}  # the driver's copy is left as it was
    assert packing.loaded_modules({"config": {}}) is None
    assert packing.with_loaded_modules(experiment, None, tmp_path / "w2") is experiment


def test_delay_models_runs_are_tested_under_other_delays_from_committed_modules(tmp_path, monkeypatch):
    """`run delay-models` tests every finished run under the test delays (a conservative run keeps
    its buffer; an observe_delay run reads the delays); the report tabulates training x test delay."""
    from reproduction import delay_tests

    (tmp_path / "tuned_examples").mkdir()
    (tmp_path / "tuned_examples" / "tiny.yaml").write_text(TINY_YAML)
    agents = ["agent_0", "agent_1"]
    defined = [
        Trial(
            "delay-models",
            "tiny-observed-s0",
            "tuned_examples/tiny.yaml",
            "tiny",
            {"task": "navigation", "training delay": delay_models.DM_OBS},
            {"action_delay": {"uniform": [0, 2]}, "observe_delay": True, "seed": 0},
            keep_modules=agents,
        ),
        Trial(
            "delay-models",
            "tiny-conservative-s0",
            "tuned_examples/tiny.yaml",
            "tiny",
            {"task": "navigation", "training delay": delay_models.DM_CONS},
            {"action_delay": {"uniform": [0, 2], "per": "step", "conservative": True}, "seed": 0},
            keep_modules=agents,
        ),
    ]
    monkeypatch.setitem(trials.CAMPAIGNS, "delay-models", lambda: list(defined))
    monkeypatch.setattr(delay_tests, "TEST_DELAYS", ["0,3", "random:0-2"])
    monkeypatch.setattr(delay_tests, "FINAL_EVAL_EPISODES", 2)
    assert scheduler.run("delay-models", jobs=2, root=tmp_path, log=lambda line: None) == 0
    shutil.rmtree(tmp_path / "results")  # the checkpoints are gone: the committed modules suffice
    for t in defined:
        data = json.loads(delay_tests.delay_tests_path(t, tmp_path).read_text())
        assert data["test_delays"] == ["0", "3", "random:0-2"] and len(data["returns"]) == 3
        assert data["episodes"] == 2 and all(np.isfinite(c["mean"]) for c in data["returns"])
    assert delay_tests.run_delay_tests(tmp_path, log=lambda line: None, defined=defined) == []  # done once
    tested = report.Cells(delay_tests.delay_test_records(tmp_path))
    assert len(tested.values("team_return", **{"test delay": "3"})) == 2
    page = report.report(root=tmp_path).read_text()
    assert f"| {delay_models.DM_CONS} | " in page and "| training delay | 0 | 3 | random:0-2 |" in page
    assert (tmp_path / "docs" / "img" / "reproduction" / "delay-models.png").is_file()


def test_a_sections_canvas_draws_each_plot_once(tmp_path):
    """A section is rendered again until its families settle; its plots are drawn on the first rendering
    only, and a plot that drew nothing gives no lines."""
    from reproduction.report.plots import Canvas

    calls = []

    def plot(out):
        calls.append(out)
        out.write_bytes(b"png")
        return out

    canvas = Canvas(tmp_path / "img")
    first = canvas.plotted("fig5", plot)
    assert first == ["", "![fig5](img/reproduction/fig5.png)"] and canvas.plotted("fig5", plot) == first
    assert calls == [tmp_path / "img" / "fig5.png"]
    assert canvas.plotted("empty", lambda out: None) == [] and canvas.plotted("empty", plot) == []


@pytest.mark.parametrize("content", [b'{"trial": {"name": "navigation-DAMA-s0"', b"\xff\xfe not utf-8", b"[1, 2]"])
def test_a_torn_result_file_is_not_a_finished_trial(tmp_path, content):
    """A result file cut short (a write that died, a full disk), not UTF-8, or not a record: the trial
    is pending again (run once more, its file replaced atomically), status counts it unfinished, and
    the report leaves it out; each with a warning naming the file."""
    trial = next(t for t in trials.trials("fig4") if t.name == "navigation-DAMA-s0")
    path = records.result_path(trial, tmp_path)
    path.parent.mkdir(parents=True)
    path.write_bytes(content)
    with pytest.warns(UserWarning, match=f"{path.name}: (a torn or unreadable result file|not a result record)"):
        assert trial in scheduler.pending("fig4", tmp_path)
    with pytest.warns(UserWarning, match=path.name):
        assert status.status("fig4", tmp_path)["finished"] == 0
    with pytest.warns(UserWarning, match=path.name):
        assert report.load_results("fig4", tmp_path) == []
    records.write_result(trial, {"trial": trial.spec(), "wall_s": 1.0}, tmp_path)  # the rerun's file replaces it
    assert records.is_finished(trial, tmp_path) and trial not in scheduler.pending("fig4", tmp_path)


def _claim_in_a_process(trial, root, barrier, done, results):
    barrier.wait()
    results.put(markers.claim(trial, root, os.getpid()) is not None)
    done.wait(30)  # alive until every racer has tried: its marker stays live


def test_two_runs_racing_for_one_trial_cannot_both_claim_it(tmp_path):
    """Check-and-mark under one lock: of four processes claiming one trial at the same moment exactly
    one gets it; a marker whose process is gone is claimed again."""
    import multiprocessing

    trial = next(t for t in trials.trials("fig4") if t.name == "navigation-DAMA-s0")
    ctx = multiprocessing.get_context("fork")
    barrier, done, results = ctx.Barrier(4), ctx.Event(), ctx.Queue()
    procs = [ctx.Process(target=_claim_in_a_process, args=(trial, tmp_path, barrier, done, results)) for _ in range(4)]
    for p in procs:
        p.start()
    won = [results.get(timeout=60) for _ in procs]
    done.set()
    for p in procs:
        p.join(timeout=60)
    assert sorted(won) == [False, False, False, True]
    assert not markers.is_running(trial, tmp_path)  # the winner's process is gone: the marker is stale
    assert markers.claim(trial, tmp_path, os.getpid()) is not None and markers.is_running(trial, tmp_path)
    assert markers.claim(trial, tmp_path, os.getpid()) is None  # held by a live process (this one)
    markers.running_marker(trial, tmp_path).unlink()  # its process wrote the result, then dropped the marker
    records.write_json(records.result_path(trial, tmp_path), {"trial": trial.spec()})
    assert markers.claim(trial, tmp_path, os.getpid()) is None  # finished between the check and the claim
    assert not markers.is_running(trial, tmp_path)


def test_result_files_are_written_whole_by_concurrent_writers(tmp_path):
    """Two writers of one result file (two runs replaying one cross-play) each write a temporary
    file of their own, so the file ends whole, as one of them wrote it; none is left behind."""
    import threading

    path = tmp_path / "crossplay.json"
    records_written = [{"writer": w, "rows": list(range(20_000))} for w in range(4)]
    threads = [threading.Thread(target=records.write_json, args=(path, r)) for r in records_written]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert json.loads(path.read_text()) in records_written
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crossplay.json"]
    assert (path.stat().st_mode & 0o777) == 0o644


def crafted_tar(members: list[tuple[str, bytes | None]], link: str | None = None) -> bytes:
    """A tar of (name, content) members (content None: a directory), and a symlink member ``link``."""
    import io
    import tarfile

    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        for name, content in members:
            info = tarfile.TarInfo(name)
            if content is None:
                info.type = tarfile.DIRTYPE
                tar.addfile(info)
            else:
                info.size = len(content)
                tar.addfile(info, io.BytesIO(content))
        if link is not None:
            info = tarfile.TarInfo(link)
            info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
            tar.addfile(info)
    return buf.getvalue()


BAD_TARS = [
    (crafted_tar([("prey", None), ("/prey/module_state.pkl", b"x")]), "'/prey/module_state.pkl' is not a path inside"),
    (crafted_tar([("/", None)]), "the member '' is not a path inside a module directory"),  # "/" read back
    (crafted_tar([("prey", None), ("prey/../../escape.pkl", b"x")]), "'prey/../../escape.pkl' is not a path inside"),
    (crafted_tar([("..", None)]), "the member '..' is not a path inside"),
    (crafted_tar([(".", None), ("./prey/module_state.pkl", b"x")]), "the member '.' is not a path inside"),
    (crafted_tar([("prey", None)], link="prey/module_state.pkl"), "'prey/module_state.pkl' is not a file in a module"),
    (crafted_tar([("module_state.pkl", b"x")]), "the member 'module_state.pkl' is not a file in a module directory"),
    (crafted_tar([("prey\\..\\x", b"x")]), "is not a path inside a module directory"),
]


@pytest.mark.parametrize("packed, message", BAD_TARS, ids=[m for _, m in BAD_TARS])
def test_kept_modules_from_a_bad_tar_change_nothing(tmp_path, packed, message):
    """Every member's name is checked before anything is extracted, and the kept module in place stays
    until new content replaces it."""
    trial = next(t for t in trials.trials("table2") if t.keep_modules)
    kept = tmp_path / trials.kept_module(trial.campaign, trial.name, trial.keep_modules[0])
    kept.mkdir(parents=True)
    (kept / "module_state.pkl").write_bytes(b"the committed weights")
    worker = tmp_path / "worker"
    for unpack in (
        lambda: packing.unpack_modules(trial, packed, tmp_path),
        lambda: packing.unpack_dirs(packed, worker),
    ):
        with pytest.raises(ValueError) as error:
            unpack()
        assert str(error.value).startswith("packed modules: ") and message in str(error.value), error.value
    assert (kept / "module_state.pkl").read_bytes() == b"the committed weights"
    assert sorted(p.name for p in kept.parent.iterdir()) == [kept.name]  # no temporary left behind
    assert not worker.exists() and not (tmp_path / "escape.pkl").exists()


def test_kept_modules_replace_the_old_ones_only_once_in_place(tmp_path, monkeypatch):
    trial = next(t for t in trials.trials("table2") if t.keep_modules)
    pid = trial.keep_modules[0]
    kept = tmp_path / trials.kept_module(trial.campaign, trial.name, pid)
    kept.mkdir(parents=True)
    (kept / "module_state.pkl").write_bytes(b"old")
    (kept / "stale.pkl").write_bytes(b"old")
    packing.unpack_modules(trial, crafted_tar([(pid, None), (f"{pid}/module_state.pkl", b"new")]), tmp_path)
    assert sorted(p.name for p in kept.iterdir()) == ["module_state.pkl"]  # replaced whole, not merged
    assert (kept / "module_state.pkl").read_bytes() == b"new"
    assert sorted(p.name for p in kept.parent.iterdir()) == [pid]
    # A move that fails halfway puts the old module back.
    rename = Path.rename

    def failing(self, target):
        if Path(target) == kept and ".unpacking-" in str(self):
            raise OSError("the move failed")
        return rename(self, target)

    monkeypatch.setattr(Path, "rename", failing)
    with pytest.raises(OSError, match="the move failed"):
        packing.unpack_modules(trial, crafted_tar([(pid, None), (f"{pid}/module_state.pkl", b"newer")]), tmp_path)
    assert (kept / "module_state.pkl").read_bytes() == b"new"
    assert sorted(p.name for p in kept.parent.iterdir()) == [pid]
