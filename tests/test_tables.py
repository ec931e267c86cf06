"""The tables' one parameter object: validated once, and the cache keys it builds are the committed cells'."""

from pathlib import Path

import pytest

from barrel_lib.decide import Setting
from barrel_lib.results import RESULTS_DIR
from barrel_lib.tables import ATTACKED_MAX_STEPS, Budget, check_parameters, defense_table, reward_table, shipped


@pytest.mark.parametrize("bad,match", [(dict(episodes=0), "episodes"), (dict(max_states=1.5), "max_states"),
                                       (dict(pgd_steps=True), "pgd_steps"), (dict(attacked_max_steps=-3), "attacked_max_steps")])
def test_a_bad_budget_stops_with_the_field_and_what_it_must_be(bad, match):
    with pytest.raises(ValueError, match=f"{match} must be a whole number of at least 1"):
        Budget(**bad)


def test_the_budget_caps_attacked_games_apart_and_keeps_all_states_when_asked():
    b = Budget(max_steps=100, attacked_max_steps=7, max_states=None)
    assert b.cap(Setting()) == 100 and b.cap(Setting(0.05)) == 7 and b.cap(Setting(recovery="mask")) == 100
    assert Budget().cap(Setting(0.1, "mask")) == ATTACKED_MAX_STEPS


def test_check_parameters_returns_the_budget_of_the_notebooks_parameters():
    b = check_parameters(game="MsPacman", eps=[0.1], episodes=3, pgd_steps=5, results_dir=None, cached_only=True)
    assert (b.episodes, b.pgd_steps, b.cached_only, b.max_states) == (3, 5, True, Budget().max_states)
    assert b.results_dir == RESULTS_DIR and check_parameters(results_dir="x").results_dir == Path("x")
    with pytest.raises(ValueError, match="max_states must be"):
        check_parameters(game="MsPacman", max_states=0)


def test_the_default_budget_finds_the_committed_cells():
    """The cells in data/results were computed before ``Budget`` existed: the keys must not have moved."""
    assert shipped("MsPacman", "bam_adv")
    cached = Budget(cached_only=True)
    t3 = defense_table("MsPacman", cached)
    assert (t3.status == "ours").all(), t3[t3.status != "ours"][["eps", "status"]]
    t2 = reward_table(["MsPacman"], cached, actions=["sampled"])
    assert (t2.status == "ours").all() and t2.regime.nunique() == 4
