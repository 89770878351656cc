"""bench.stats against the published definitions on cases small enough to compute by hand (and against
rliable itself where it imports)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from bench import stats
from bench.stats import Interval


def _samples(*tasks: list[float]) -> list[np.ndarray]:
    return [np.asarray(t, dtype=float)[None, :] for t in tasks]


# ---- the one Student-t interval -----------------------------------------------------------------------
@pytest.mark.parametrize("n, t975", [(2, 12.7062047), (5, 2.7764451), (10, 2.2621572), (12, 2.2009852),
                                     (40, 2.0226909)])
def test_t_interval_uses_the_t_quantile_at_every_size(n, t975):
    """The two old tables disagreed from 10 values (planbench: 1.96 after 9 dof) and from 32 (report)."""
    x = np.arange(n, dtype=float)
    m, half = stats.t_interval(x)
    assert m == pytest.approx(x.mean())
    assert half == pytest.approx(t975 * x.std(ddof=1) / math.sqrt(n), rel=1e-7)


def test_t_interval_edges():
    assert math.isnan(stats.t_interval([])[0])
    m, half = stats.t_interval([3.0])
    assert m == 3.0 and math.isnan(half)
    assert stats.t_interval([2.0] * 7) == (2.0, 0.0)


def test_report_and_planbench_share_the_interval():
    from bench.results.aggregate import mean_ci
    from bench.speed.plan_tables import t_interval as ci95

    x = [0.2, 0.5, 0.4, 0.9, 0.7, 0.1, 0.3, 0.8, 0.6, 0.55, 0.45]  # 10 dof: planbench used 1.96 here
    assert mean_ci(x) == ci95(x) == stats.t_interval(x)


# ---- normalised scores --------------------------------------------------------------------------------
def test_quality_score_from_the_lower_bound():
    lb, i_max = 41, 126
    assert stats.quality_score(1.0, 44 / lb) == pytest.approx(lb / 44)  # full coverage in 44 steps: LB / steps
    assert stats.quality_score(0.5, i_max / lb) == pytest.approx(0.5 * lb / i_max)  # censored: cov * LB / i_max
    assert math.isnan(stats.quality_score(1.0, 0.0))


def test_record_scores_average_episodes():
    from types import SimpleNamespace as Rec  # what record_scores reads of a Record

    rec = Rec(episodes=[{"coverage": 1.0, "makespan_ratio": 1.25}, {"coverage": 0.6, "makespan_ratio": 3.0}],
              metrics={"coverage": 0.8, "makespan_ratio": 2.125})
    got = stats.record_scores(rec)  # type: ignore[arg-type]
    assert got["coverage"] == pytest.approx(0.8)
    assert got["quality"] == pytest.approx((0.8 + 0.2) / 2)  # not 0.8 / 2.125: the mean of per-episode scores
    no_episodes = Rec(episodes=None, metrics={"coverage": 1.0, "makespan_ratio": 1.25})
    assert stats.record_scores(no_episodes)["quality"] == 0.8  # type: ignore[arg-type]


# ---- aggregates: hand cases ---------------------------------------------------------------------------
def test_iqm_hand_case():
    # 8 runs pooled over two tasks: drop the 2 lowest and 2 highest, mean of 3, 4, 5, 6
    assert stats.iqm(_samples([1, 8, 3, 6], [2, 7, 4, 5]))[0] == pytest.approx(4.5)
    # 5 runs: int(1.25) = 1 dropped at each end (scipy.stats.trim_mean, as rliable)
    assert stats.iqm(_samples([0, 10, 1, 2, 3]))[0] == pytest.approx(2.0)


def test_mean_median_gap_hand_case():
    s = _samples([0.2, 0.4], [1.0, 1.0], [0.5, 1.5])  # task means 0.3, 1.0, 1.0
    assert stats.mean(s)[0] == pytest.approx(2.3 / 3)
    assert stats.median(s)[0] == pytest.approx(1.0)
    # min(score, 1): 0.2, 0.4, 1, 1, 0.5, 1 -> mean 4.1 / 6
    assert stats.optimality_gap(s)[0] == pytest.approx(1 - 4.1 / 6)


def test_profile_hand_case():
    prof = stats.profile([0.0, 0.5, 0.9, 1.0])(_samples([0.2, 0.5], [0.8, 1.0]))[0]
    assert prof.tolist() == [1.0, 0.5, 0.25, 0.0]  # strictly above each threshold


def test_improvement_hand_cases():
    # x = 3, 4 against y = 1, 2, 5: 3 > 1, 3 > 2, 4 > 1, 4 > 2 -> 4 of 6 pairs
    assert stats.improvement(np.array([[3.0, 4.0]]), np.array([[1.0, 2.0, 5.0]]))[0] == pytest.approx(2 / 3)
    # 1, 2, 3 against 0, 2, 4: 4 wins and 1 tie of 9 pairs
    assert stats.improvement(np.array([[1.0, 2, 3]]), np.array([[0.0, 2, 4]]))[0] == pytest.approx(4.5 / 9)
    p = stats.probability_of_improvement({"a": [3, 4], "b": [1, 1]}, {"a": [1, 2, 5], "b": [1, 1]}, reps=200)
    assert p.point == pytest.approx((2 / 3 + 0.5) / 2)  # averaged over tasks; identical runs: 1/2


def test_stratified_bootstrap_resamples_within_tasks():
    """Task A has runs 0 and 1, task B the single run 2. Resampling within tasks, A's mean is 0, 1/2 or 1
    with probabilities 1/4, 1/2, 1/4 and B's is always 2, so the mean over tasks is 1, 1.25 or 1.5; a
    bootstrap that pooled the three runs would give other values (all three 0s, say: 0)."""
    dist = stats.bootstrap_distribution([np.array([0.0, 1.0]), np.array([2.0])], stats.mean, 40_000,
                                        np.random.default_rng(1))
    values, counts = np.unique(dist, return_counts=True)
    assert values.tolist() == [1.0, 1.25, 1.5]
    assert counts / counts.sum() == pytest.approx([0.25, 0.5, 0.25], abs=0.01)
    iv = stats.stratified_interval({"A": [0.0, 1.0], "B": [2.0]}, stats.mean, reps=40_000)
    assert (iv.point, iv.lo, iv.hi) == (1.25, 1.0, 1.5)


def test_bootstrap_is_seeded_and_needs_no_global_state():
    scores = {"E1": [0.1, 0.5, 0.9, 0.3], "E2": [0.2, 0.4, 0.6]}
    np.random.seed(123)  # noqa: NPY002 - the global state must not matter
    a = stats.stratified_interval(scores, stats.iqm, reps=3000, rng=np.random.default_rng(7))
    np.random.seed(999)  # noqa: NPY002
    b = stats.stratified_interval(scores, stats.iqm, reps=3000, rng=np.random.default_rng(7))
    assert a == b and a.lo <= a.point <= a.hi
    c = stats.bootstrap_mean([1.0, 1.0, 1.0])
    assert c == Interval(1.0, 1.0, 1.0)  # no spread, no interval


def test_chunked_bootstrap_matches_its_own_statistic():
    """Large replicate counts are drawn in chunks; the profile statistic stays a fraction per threshold."""
    rng = np.random.default_rng(0)
    tasks = [rng.random(7), rng.random(5)]
    dist = stats.bootstrap_distribution(tasks, stats.profile(np.linspace(0, 1, 11)), 500, rng, cost=11)
    assert dist.shape == (500, 11) and ((dist >= 0) & (dist <= 1)).all()
    assert (np.diff(dist, axis=1) <= 0).all()  # fraction above a threshold never grows with it


# ---- probability of improvement: symmetry -------------------------------------------------------------
def test_improvement_matrix_is_complementary():
    rng = np.random.default_rng(3)
    scores = {name: {t: rng.random(5) + shift for t in ("E1", "E2", "E3")}
              for name, shift in (("ppo", 0.0), ("ga", 0.3), ("random", -0.2))}
    mat = stats.improvement_matrix(scores, reps=500)
    for x in scores:
        assert mat[x, x].point == 0.5
        for y in scores:
            assert mat[x, y].point + mat[y, x].point == pytest.approx(1.0)
            assert mat[x, y].lo == pytest.approx(1 - mat[y, x].hi)
    # without ties, computed independently in both directions, the point estimates still add up to 1
    for x in scores:
        for y in scores:
            if x != y:
                p = stats.probability_of_improvement(scores[x], scores[y], reps=10).point
                q = stats.probability_of_improvement(scores[y], scores[x], reps=10).point
                assert p + q == pytest.approx(1.0)
    assert mat["ga", "random"].point > 0.8 and mat["ga", "random"].lo > 0.5


def test_aggregate_intervals_do_not_depend_on_other_planners():
    rng = np.random.default_rng(5)
    a = {"E1": rng.random(5), "E2": rng.random(5)}
    b = {"E1": rng.random(5), "E2": rng.random(5)}
    alone = stats.aggregate_intervals({"a": a}, reps=2000)
    both = stats.aggregate_intervals({"b": b, "a": a}, reps=2000)
    assert alone["a"] == both["a"]
    for name, iv in alone["a"].items():
        assert iv.lo <= iv.point <= iv.hi, name


def test_performance_profiles_bands():
    prof = stats.performance_profiles({"x": {"E1": [0.2, 0.6, 0.9], "E2": [0.4, 0.5, 1.0]}}, [0.0, 0.5, 1.0],
                                      reps=1000)
    point, lo, hi = prof["x"]
    assert point.tolist() == pytest.approx([1.0, 3 / 6, 0.0])
    assert (lo <= point + 1e-12).all() and (point <= hi + 1e-12).all()


# ---- against rliable: its numbers, computed once and pinned here ---------------------------------------------
# rliable does not import beside this project's pandas 3 (its arch must be < 8), so CI needs no rliable: the
# numbers below are rliable 1.2.0's (arch 7.2.0, pandas 2.3.3, numpy 2.4.6, a separate Python 3.11 venv) on
# the same inputs, from `metrics.aggregate_iqm/_mean/_median/_optimality_gap(runs_x)`,
# `metrics.probability_of_improvement(runs_x, runs_y)`, `library.create_performance_profile({"x": runs_x},
# taus, reps=10)` and, after `np.random.seed(0)`, `library.get_interval_estimates({"x": runs_x},
# lambda m: np.array([metrics.aggregate_iqm(m)]), reps=20_000)`.
RLIABLE = {"iqm": 0.48094055030764, "mean": 0.486630725064438, "median": 0.46533749075369857,
           "optimality_gap": 0.5133692749355621, "probability_of_improvement": 0.6791666666666666,
           "profile": [30 / 30, 28 / 30, 23 / 30, 20 / 30, 18 / 30, 16 / 30, 11 / 30, 7 / 30, 6 / 30, 3 / 30, 0.0],
           "iqm_interval": (0.3439355309764314, 0.6177041239070696)}


def test_against_rliable():
    rng = np.random.default_rng(11)
    runs_x, runs_y = rng.random((10, 3)), rng.random((8, 3)) * 0.8  # (runs, tasks)
    tx = {j: runs_x[:, j] for j in range(3)}
    ty = {j: runs_y[:, j] for j in range(3)}
    s = [runs_x[:, j][None, :] for j in range(3)]
    assert stats.iqm(s)[0] == pytest.approx(RLIABLE["iqm"], rel=1e-12)
    assert stats.mean(s)[0] == pytest.approx(RLIABLE["mean"], rel=1e-12)
    assert stats.median(s)[0] == pytest.approx(RLIABLE["median"], rel=1e-12)
    assert stats.optimality_gap(s)[0] == pytest.approx(RLIABLE["optimality_gap"], rel=1e-12)
    assert stats.probability_of_improvement(tx, ty, reps=10).point == pytest.approx(
        RLIABLE["probability_of_improvement"], rel=1e-12)
    taus = np.linspace(0, 1, 11)
    assert stats.profile(taus)(s)[0] == pytest.approx(RLIABLE["profile"], rel=1e-12)
    # intervals: same definition, other random numbers
    ours = stats.stratified_interval(tx, stats.iqm, reps=20_000)
    assert ours.point == pytest.approx(RLIABLE["iqm"], rel=1e-12)
    assert (ours.lo, ours.hi) == pytest.approx(RLIABLE["iqm_interval"], abs=0.01)


def test_trim_mean_convention():
    """IQM as rliable computes it: scipy's trim_mean over the flattened runs x tasks."""
    x = np.random.default_rng(2).random((6, 2))
    assert stats.iqm([x[:, 0][None, :], x[:, 1][None, :]])[0] == pytest.approx(
        scipy.stats.trim_mean(x, 0.25, axis=None))
