"""The paper's numbers in data/paper: shape, a few cells against the TeX, and the paper's own arithmetic."""

import pytest

from barrel_lib.core import paper
from barrel_lib.training.checkpoints import REGIMES
from barrel_lib.method.envs import GAMES


def test_tables_have_one_row_per_cell():
    t2, t3, t1 = paper.table2(), paper.table3(), paper.table1()
    assert len(t2) == 3 * 4 * 2 and set(t2.regime) == set(REGIMES) and set(t2.game) == set(GAMES)
    assert len(t3) == 3 * 4 * 4 and set(t3.eps) == set(paper.EPSILONS)
    assert len(t1) == 3 * 3 and not t2.duplicated(["game", "regime", "env"]).any()


def test_a_few_cells_read_as_in_the_tex():
    t2 = paper.table2().set_index(["game", "regime", "env"])
    assert tuple(t2.loc[("MsPacman", "bam", "attacked")]) == (70.0, 0.0)
    assert tuple(t2.loc[("Breakout", "nature", "default")]) == (166.2, 105.3)
    assert tuple(t2.loc[("SpaceInvaders", "nature_adv", "attacked")]) == (166.5, 74.8)
    t3 = paper.table3().set_index(["game", "metric", "eps"])["value"]
    assert t3[("Breakout", "successful_attacks", 0.5)] == 84.54
    assert t3[("MsPacman", "reversed_top2", 0.1)] == 34.627
    assert t3[("SpaceInvaders", "reversed_top1", 0.1)] == 0.045
    assert paper.parameter_totals() == {"nature": 2_246_416, "bam": 2_248_409}


def test_table1_is_consistent_with_table2_and_its_own_ratios():
    t1 = paper.table1().set_index(["game", "row"])["mean"]
    attacked = paper.table2().query("env == 'attacked'").groupby("game")["mean"].max()
    for game in GAMES:
        assert t1[(game, "best_baseline")] == attacked[game]  # the best attacked score of Table 2
        ratio = t1[(game, "bam_adv_recovery")] / t1[(game, "best_baseline")]
        assert ratio == pytest.approx(t1[(game, "ratio")], abs=0.01)


def test_table3_meets_reversed_any_over_all_states_bound():
    t3 = paper.table3().pivot_table(index=["game", "eps"], columns="metric", values="value")
    assert (t3["reversed_any"] >= 100 - t3["successful_attacks"] - 0.02).all()
