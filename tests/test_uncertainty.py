import numpy as np
import pytest

from barrel_lib.analysis.uncertainty import mean_ci, rate_ci, ratio_ci, iqm, pooled_mean, stratified_ci


def test_mean_interval_covers_the_mean_and_narrows_with_more_games():
    rng = np.random.default_rng(1)
    few, many = rng.normal(100, 20, 10), rng.normal(100, 20, 1000)
    lo, hi = mean_ci(few)
    assert lo < few.mean() < hi
    lo2, hi2 = mean_ci(many)
    assert hi2 - lo2 < (hi - lo) / 5


def test_rate_interval_resamples_games_not_states():
    # two games: one all hits (900 states), one all misses (100 states). Resampling states would give a
    # tiny interval around 90%; resampling games spans nearly 0-100%.
    flags = np.r_[np.ones(900), np.zeros(100)]
    games = np.r_[np.zeros(900), np.ones(100)]
    lo, hi = rate_ci(flags, games)
    assert lo == pytest.approx(0.0) and hi == pytest.approx(100.0)


def test_ratio_interval_contains_the_ratio_of_means():
    a, b = np.array([6.0, 8, 10, 12]), np.array([2.0, 2, 3, 3])
    lo, hi = ratio_ci(a, b)
    assert lo < a.mean() / b.mean() < hi


def test_the_iqm_is_the_mean_of_the_middle_half_of_all_scores_pooled():
    assert iqm([np.array([0.0, 1, 2, 3]), np.array([4.0, 5, 6, 100])]) == 3.5  # trims 0, 1 and 6, 100
    assert pooled_mean([np.array([0.0, 2]), np.array([10.0, 10, 10])]) == 5.5  # per task first, then over tasks


def test_the_stratified_bootstrap_resamples_games_within_each_task_never_across():
    # one task all 0, the other all 1: every stratified replicate keeps 5 of each, so its mean is exactly 0.5;
    # a bootstrap over the pooled 10 games would draw unequal halves and spread
    lo, hi = stratified_ci([np.zeros(5), np.ones(5)], pooled_mean)
    assert lo == hi == 0.5
    lo, hi = stratified_ci([np.arange(10.0)], pooled_mean)
    assert 2.0 < lo < 4.5 < hi < 7.0
    assert np.isnan(stratified_ci([np.zeros(3), np.array([])], iqm)[0])
