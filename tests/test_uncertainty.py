import numpy as np
import pytest

from barrel_lib.uncertainty import mean_ci, rate_ci, ratio_ci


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
