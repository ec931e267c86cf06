"""Pages that read a regime at several trainings (budgets and seeds, issue 35): the cell names, the rows that say
which training they read, the table reader that selects one, and the verdicts at a training other than 2M."""

import pandas as pd
import pytest

from barrel_lib.analysis.results import Status, Tables, of_training
from barrel_lib.analysis.tables import Budget, defense_table, reward_table, shipped, summary_table
from barrel_lib.core.registry import PAPER_STEPS, PAPER_STRENGTH_STEPS, REGIMES, Trained, trainings
from barrel_lib.core.paths import REPO_ROOT
from barrel_lib.report.verdicts import JUDGED, Verdict, claims, defense_verdicts, table3_claims, table3_gains
from barrel_lib.training.config import TrainConfig

RESULTS = REPO_ROOT / "data" / "results"


@pytest.mark.parametrize("steps, seed", [(PAPER_STEPS, 0), (PAPER_STRENGTH_STEPS, 0), (PAPER_STEPS, 2), (PAPER_STRENGTH_STEPS, 1)])
def test_a_trainings_cell_name_is_the_name_the_queue_ships_it_under(steps, seed):
    for regime, (arch, adversarial) in REGIMES.items():
        cfg = TrainConfig(game="MsPacman", arch=arch, adversarial=adversarial, timesteps=steps, seed=seed)
        assert Trained(steps, seed).name(regime) == cfg.name


def test_bad_budgets_and_seeds_say_what_a_training_is():
    for bad in (dict(steps=0), dict(seed=-1), dict(steps=2.5e6), dict(seed=True)):
        with pytest.raises(ValueError, match="whole number"):
            Trained(**bad)
    assert trainings([PAPER_STRENGTH_STEPS, PAPER_STEPS], [1, 0])[0] == Trained()  # the default first: verdicts stand on it
    assert len(trainings([PAPER_STEPS, PAPER_STEPS], [0])) == 1


def test_the_table_reader_selects_one_training_and_reads_old_tables_as_the_default(tmp_path):
    pd.DataFrame({"game": ["MsPacman"] * 3, "steps": [PAPER_STEPS, PAPER_STRENGTH_STEPS, PAPER_STEPS],
                  "seed": [0, 0, 1], "x": [1, 2, 3]}).to_csv(tmp_path / "table2_reward.csv", index=False)
    pd.DataFrame({"game": ["MsPacman"], "x": [9]}).to_csv(tmp_path / "table1_summary.csv", index=False)
    assert list(Tables(tmp_path).get("table2").x) == [1]
    assert list(Tables(tmp_path, Trained(PAPER_STRENGTH_STEPS)).get("table2").x) == [2]
    assert list(Tables(tmp_path, Trained(seed=1)).get("table2").x) == [3]
    assert Tables(tmp_path, Trained(seed=5)).get("table2") is None  # no row of that training
    assert list(Tables(tmp_path).get("table1").x) == [9]  # a table from before the training columns: 2M, seed 0
    assert Tables(tmp_path, Trained(PAPER_STRENGTH_STEPS)).get("table1") is None


def test_rows_of_each_training_read_that_trainings_cell_and_say_so_when_it_is_not_trained():
    budget = Budget(cached_only=True)
    trained = [Trained(), Trained(3_000_000, 7)]  # a training no queue line trains
    df = reward_table(["MsPacman"], budget, trained=trained)
    for t in trained:
        part = of_training(df, t)
        assert set(part.model) == {t.name(r) for r in REGIMES}
        for _, r in part.iterrows():
            assert (r.status == Status.NOT_TRAINED) == (not shipped("MsPacman", r.model))
    odd = of_training(df, trained[1])
    assert (odd.status == Status.NOT_TRAINED).all() and odd.command.str.contains("--seed 7 --timesteps 3000000").all()
    assert set(odd.regime) == set(REGIMES)  # the paper's regime stays the row's regime: its reference numbers
    t1 = summary_table(["MsPacman"], budget, trained=trained[1])
    assert (t1.status == Status.NOT_TRAINED).all() and (t1.steps == 3_000_000).all()


def test_the_committed_tables_hold_each_training_the_pages_read():
    for table in ("table1", "table2"):
        df = Tables(RESULTS).get(table)
        assert (df.steps == PAPER_STEPS).all() and (df.seed == 0).all()
        params = Tables(RESULTS).parameters(table)
        for t in trainings(params["budgets"], params["seeds"]):
            assert Tables(RESULTS, t).get(table) is not None, (table, t)


def test_table3_and_its_verdicts_at_another_training_read_that_agents_cells(monkeypatch):
    """The 10M run's 2M snapshot stands in for a 10M agent (it is shipped, its Table 3 cells at 0.01 and 0.05 are
    committed): the rows, the verdicts and the claims at that training read its cells, not the 2M agent's."""
    strength = Trained(PAPER_STRENGTH_STEPS)
    standin = "bam_adv-t10000000-at2000000"
    name = Trained.name
    monkeypatch.setattr(Trained, "name", lambda self, regime: standin if self == strength and regime == "bam_adv" else name(self, regime))
    budget = Budget(cached_only=True)
    at = defense_table("MsPacman", budget, eps=[0.01, 0.05], trained=strength)
    base = defense_table("MsPacman", budget, eps=[0.01, 0.05])
    assert (at.status == Status.OURS).all() and set(at.model) == {standin} and set(at.regime) == {"bam_adv"}
    assert (at.steps == PAPER_STRENGTH_STEPS).all() and (base.steps == PAPER_STEPS).all()
    ours = at.set_index(["metric", "eps"]).ours
    assert not ours.equals(base.set_index(["metric", "eps"]).ours)  # another agent's decisions
    lines = defense_verdicts(at, RESULTS, strength)
    assert any("Table 3, MsPacman: attacks switch the selected action" in line for line in lines)
    # the claims at that training judge its cells: recovery's gain per epsilon from the stand-in's state cells
    gains = table3_gains(Tables(RESULTS, strength), "MsPacman")
    assert set(gains) == {0.01, 0.05} and gains != table3_gains(Tables(RESULTS), "MsPacman")
    judged = {c.claim: c.verdict for c in table3_claims("MsPacman", at, gains, standin)}
    assert all(v in JUDGED for v in judged.values()) and len(judged) == 2
    # Breakout's BAM-CNN-Adv. is not trained at that budget: its claims say so
    df = claims(RESULTS, strength).set_index("claim").verdict
    assert df["Table 3, Breakout: recovery restores clean actions the attack switched, up to a certain level (at some eps)"] == Verdict.NOT_TRAINED.value


def test_claims_at_another_training_are_a_subset_of_the_default_claims():
    default, other = claims(RESULTS), claims(RESULTS, Trained(3_000_000, 7))
    assert set(other.claim) <= set(default.claim) and len(other) >= 20
    assert (other.verdict == Verdict.NOT_TRAINED.value).all()
