"""reproduction.report.aggregate (rliable): the probability of improvement, the IQM and the
normalization on small synthetic cases whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from reproduction.report import aggregate


def test_probability_of_improvement_of_known_cases():
    x = np.array([[3.0, 13.0], [4.0, 14.0], [5.0, 15.0]])  # 3 runs x 2 tasks
    assert aggregate.probability_of_improvement(x, x - 10.0).value == 1.0  # every run of X above every run of Y
    assert aggregate.probability_of_improvement(x - 10.0, x).value == 0.0
    assert aggregate.probability_of_improvement(x, x).value == 0.5  # the same runs: ties count half
    # Task 1: X beats Y in 2 of the 3 x 3 pairs... computed by hand: x = 1, 2, 3 against y = 2.5, 2.5, 2.5
    # -> P = 3/9 (only x = 3 wins); task 2 X always wins -> P = 1; the mean over tasks is (1/3 + 1) / 2.
    p = aggregate.probability_of_improvement(np.array([[1.0, 5.0], [2.0, 6.0], [3.0, 7.0]]), np.array([[2.5, 0.0]] * 3))
    assert p.value == pytest.approx((1 / 3 + 1) / 2) and p.low <= p.value <= p.high and (p.tasks, p.runs) == (2, 3)


def test_the_vectorized_improvement_is_rliables():
    from rliable import metrics

    rng = np.random.default_rng(1)
    for shape_x, shape_y in (((5, 7), (5, 7)), ((3, 4), (6, 4))):
        x, y = rng.normal(size=shape_x).round(1), rng.normal(size=shape_y).round(1)  # rounded: ties happen
        assert aggregate._improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y))
    assert aggregate._improvement(x, x) == metrics.probability_of_improvement(x, x) == 0.5


def test_iqm_is_the_mean_of_the_middle_half():
    scores = np.arange(1.0, 9.0).reshape(4, 2)  # 1..8: the middle half is 3, 4, 5, 6
    est = aggregate.iqm(scores)
    assert est.value == pytest.approx(4.5) and est.low <= est.value <= est.high
    assert aggregate.iqm(scores) == est  # seeded: the same interval on every run
    x = np.random.default_rng(0).normal(size=(3, 9))
    assert aggregate.probability_of_improvement(x, x - 0.3) == aggregate.probability_of_improvement(x, x - 0.3)


def test_normalized_scores_and_errors():
    np.testing.assert_allclose(aggregate.normalized([-80.0, -40.0, -20.0], random=-80.0, reference=-40.0), [0, 1, 1.5])
    with pytest.raises(ValueError, match="reference equals the random policy"):
        aggregate.normalized([1.0], 2.0, 2.0)
    with pytest.raises(ValueError, match="same tasks"):
        aggregate.probability_of_improvement(np.ones((3, 2)), np.ones((3, 1)))
    with pytest.raises(ValueError, match=r"\(runs, tasks\)"):
        aggregate.iqm(np.ones(3))


def test_performance_profiles_plot(tmp_path):
    rng = np.random.default_rng(0)
    out = aggregate.performance_profiles(
        {"DAMA": rng.normal(1.0, 0.2, (5, 4)), "MA": rng.normal(0.6, 0.2, (5, 4))}, tmp_path / "p.png", "score"
    )
    assert out.is_file() and out.stat().st_size > 1000
