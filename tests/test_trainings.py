"""Pages that read a regime at several trainings (budgets and seeds, issue 35): the cell names, the rows that say
which training they read, the table reader that selects one, and the verdicts at a training other than 2M."""

import pandas as pd
import pytest

from barrel_lib.analysis.results import Status, Tables, of_training
from barrel_lib.analysis.tables import Budget, defense_table, reward_table, shipped, summary_table
from barrel_lib.core.registry import PAPER_STEPS, PAPER_STRENGTH_STEPS, REGIMES, Trained, by_budget, trainings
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


def test_seeds_are_pooled_within_a_budget_and_only_where_two_remain():
    a, b, c = Trained(PAPER_STEPS, 0), Trained(PAPER_STEPS, 2), Trained(PAPER_STRENGTH_STEPS, 0)
    assert by_budget([c, a, b]) == [[a, b]]  # the 10M budget has one seed: nothing to pool
    assert by_budget([c, a, b, Trained(PAPER_STRENGTH_STEPS, 1)])[1] == [c, Trained(PAPER_STRENGTH_STEPS, 1)]
    assert by_budget([a, b, c], keep=lambda t: t.seed != 2) == []  # the filter leaves one seed of 2M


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
        from barrel_lib.analysis.tables import planned

        for t in trainings(params["budgets"], params["seeds"]):
            # a training with an agent shipped or queued has its rows; one with neither is named in a line, not rows
            assert (Tables(RESULTS, t).get(table) is not None) == (t.is_default or planned(params["games"], t)), (table, t)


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


def test_the_pages_read_the_trainings_the_registry_says_they_read():
    from barrel_lib.core.registry import DEFAULT_BUDGETS, DEFAULT_SEEDS, NOTEBOOKS
    from barrel_lib.report.params import defaults

    for name in ("reward_table", "summary_table", "defense_table", "attention", "qualitative"):
        d = defaults(name)
        assert d["budgets"] == list(DEFAULT_BUDGETS) and d["seeds"] == list(DEFAULT_SEEDS), name
        # a newly shipped agent of any of those trainings makes the page stale (its ``uses`` match it)
        names = {t.name("bam_adv") for t in trainings(d["budgets"], d["seeds"])}
        assert names <= {u.split("/")[1] for u in NOTEBOOKS[name].uses}, name


def test_an_interval_over_seeds_covers_the_spread_between_seeds():
    import numpy as np

    from barrel_lib.analysis.uncertainty import mean_ci, seed_spread, seeds_ci

    rng = np.random.default_rng(1)
    alike = [rng.normal(100, 20, 30) for _ in range(3)]
    apart = [rng.normal(m, 20, 30) for m in (60, 100, 140)]
    lo_a, hi_a = seeds_ci(alike)
    lo_b, hi_b = seeds_ci(apart)
    assert lo_a < 100 < hi_a and (hi_b - lo_b) > 2 * (hi_a - lo_a)  # seeds that disagree widen it
    assert lo_b < 70 and hi_b > 130  # it reaches toward the extreme seeds' means
    one = rng.normal(50, 10, 30)
    assert np.allclose(seeds_ci([one]), mean_ci(one), atol=1.0)  # one seed: the interval over games
    s = seed_spread(apart)
    assert 30 < s["between_seeds_sd"] < 50 and 15 < s["between_games_sd"] < 25
    assert np.isnan(seed_spread([one])["between_seeds_sd"])
    assert np.isnan(seeds_ci([one, []])[0])


def test_the_table_over_seeds_pools_an_agents_seeds_and_only_where_it_has_two(monkeypatch):
    """The 10M run's 2M snapshot stands in for a second seed of MsPacman BAM-CNN-Adv. (shipped, clean cells committed)."""
    import numpy as np

    from barrel_lib.analysis.tables import reward_cell, seeds_table
    from barrel_lib.method.decide import Setting

    standin, second = "bam_adv-t10000000-at2000000", Trained(seed=1)
    name = Trained.name
    monkeypatch.setattr(Trained, "name", lambda self, regime: standin if self == second and regime == "bam_adv" else name(self, regime))
    budget = Budget(cached_only=True)
    df = seeds_table(["MsPacman"], budget, actions=["sampled"], trained=[Trained(), second])
    assert len(df) == 1  # the attacked cell of the stand-in is not computed, and no other agent has a second seed
    row = df.iloc[0]
    assert (row.regime, row.env, row.n_seeds, row.seeds) == ("bam_adv", "default", 2, "0 1")
    a, b = (np.mean(reward_cell("MsPacman", n, Setting(), "sampled", budget)["scores"]) for n in ("bam_adv", standin))
    assert np.isclose(row["mean"], (a + b) / 2) and row.ci_low < min(a, b) + 1 and row.ci_high > max(a, b) - 1
    assert seeds_table(["MsPacman"], budget, actions=["sampled"], trained=[Trained()]).empty  # one seed: nothing to pool


def test_table2s_claims_judge_an_agent_with_several_seeds_on_seeds_and_games():
    """Synthetic scores: BAM-CNN-Adv. clean with three seeds whose means disagree. One seed of it clears the
    adversarial-training claim; over all three the interval spans 0: inconclusive where one seed looked clear."""
    import numpy as np

    from barrel_lib.analysis.uncertainty import Runs, diff_ci, diff_interval
    from barrel_lib.report.verdicts import table2_claims

    rng = np.random.default_rng(3)
    games = lambda m: rng.normal(m, 30, 30)  # noqa: E731
    base = {("MsPacman", r, e, "sampled"): games(400) for r in REGIMES for e in ("default", "attacked")}
    one = {**base, ("MsPacman", "bam_adv", "default", "sampled"): games(600)}
    many = {**base, ("MsPacman", "bam_adv", "default", "sampled"): Runs([games(600), games(250), games(380)])}
    claim = "Results, MsPacman: adversarial training can improve clean performance"
    v_one = {c.claim: c for c in table2_claims(one, ["MsPacman"])}[claim]
    v_many = {c.claim: c for c in table2_claims(many, ["MsPacman"])}[claim]
    assert v_one.verdict == Verdict.REPRODUCED and v_many.verdict == Verdict.INCONCLUSIVE
    assert "bam_adv (3 seeds) - bam" in v_many.evidence
    # one seed on each side: the interval is the plain one over games, draw for draw
    a, b = games(10), games(5)
    assert diff_interval(a, b) == diff_ci(a, b)
    with pytest.raises(ValueError, match="at least one seed"):
        Runs([])


def test_table1_over_seeds_pools_the_recovered_agents_seeds_and_its_claim_judges_on_them(monkeypatch):
    """Synthetic cells: BAM-CNN-Adv. recovered under attack with three seeds whose means disagree (300, 100, 320),
    the baselines with seed 0 only (Nature-CNN the best, 150). Seed 0 alone clears Table 1's claim; over the three
    seeds the ratio's interval reaches below 1 (a draw of seed 1 thrice has ratio 0.67): inconclusive."""
    import numpy as np

    from barrel_lib.analysis import tables
    from barrel_lib.analysis.uncertainty import ratio_ci, ratio_interval
    from barrel_lib.report.verdicts import table1_claim

    rng = np.random.default_rng(5)
    games = lambda m: rng.normal(m, 20, 30)  # noqa: E731
    seeds = [Trained(seed=s) for s in (0, 1, 2)]
    recovered = {t.name("bam_adv"): games(m) for t, m in zip(seeds, (300, 100, 320))}
    attacked = {Trained().name(r): games(m) for r, m in zip(REGIMES, (150, 120, 90, 60))}
    monkeypatch.setattr(tables, "shipped", lambda game, name: name in recovered or name in attacked)
    cell = lambda x: {"scores": x, "mean": x.mean(), "std": x.std()}  # noqa: E731
    monkeypatch.setattr(tables, "random_cell", lambda game, budget: cell(games(50)))
    monkeypatch.setattr(tables, "reward_cell", lambda game, name, setting, actions, budget:
                        cell(recovered[name] if setting.recovery else attacked.get(name, games(40))))
    row = tables.summary_seeds_row("MsPacman", Budget(cached_only=True), 0.05, "mask", "sampled", seeds)
    assert (row["n_seeds"], row["seeds"], row["best_baseline"], row["baseline_seeds"]) == (3, "0 1 2", "nature", "0")
    means = [v.mean() for v in recovered.values()]
    assert np.isclose(row["recovery_mean"], np.mean(means)) and np.isclose(row["ratio"], np.mean(means) / attacked["nature"].mean())
    assert row["ratio_ci_low"] < 1 < row["ratio"] < row["ratio_ci_high"]
    assert 80 < row["recovery_between_seeds_sd"] < 140 and "seed 1: x0.6" in row["seed_ratios"]
    assert tables.summary_seeds_row("MsPacman", Budget(cached_only=True), 0.05, "mask", "sampled", seeds[:1]) is None
    one = tables.summary_table(["MsPacman"], Budget(cached_only=True)).iloc[0]  # seed 0: its own games only
    c_one, c_many = table1_claim(one), table1_claim(pd.Series(row))
    assert c_one.verdict == Verdict.REPRODUCED and c_many.verdict == Verdict.INCONCLUSIVE
    assert "over 3 seeds" in c_many.evidence and "seeds" not in c_one.evidence
    a, b = games(10), games(10)
    assert ratio_interval(a, b) == ratio_ci(a, b)  # one seed each: the plain interval over games, draw for draw


def test_table3_over_seeds_averages_each_seeds_rate_and_its_claims_say_so(monkeypatch):
    """Synthetic state cells: three seeds of BAM-CNN-Adv. whose attacks switch 90%, 50% and 100% of the actions
    (10 games of 20 states each). Over seeds the rate is their mean and its interval reaches the extreme seeds; the
    successful-attacks claim is then inconclusive where each seed's own interval is not."""
    import numpy as np

    from barrel_lib.analysis import tables
    from barrel_lib.analysis.uncertainty import rate_ci, seeds_rate_ci

    rng = np.random.default_rng(2)

    def state_cell(switched, restored):
        n = 200
        clean = np.zeros(n, int)
        attacked = np.where(rng.random(n) < switched, 1, 0)
        recovered = np.where((attacked == 1) & (rng.random(n) < restored), 0, attacked)
        return {"clean": clean, "attacked": attacked, "recovered": recovered, "clean_top2": np.stack([clean, clean + 2], 1),
                "game": np.repeat(np.arange(10), 20)}

    seeds = [Trained(seed=s) for s in (0, 1, 2)]
    cells = {t.name("bam_adv"): state_cell(p, 0.2) for t, p in zip(seeds, (0.9, 0.5, 1.0))}
    monkeypatch.setattr(tables, "shipped", lambda game, name: name in cells)
    monkeypatch.setattr(tables, "state_cell", lambda game, name, setting, budget: cells[name])
    df = tables.defense_seeds_table("MsPacman", Budget(), [0.05], "mask", seeds)
    assert set(df.metric) == set(tables.METRICS) and (df.n_seeds == 3).all() and (df.seeds == "0 1 2").all()
    hit = df.set_index("metric").loc["successful_attacks"]
    each = [100 * np.mean(c["attacked"] != c["clean"]) for c in cells.values()]
    assert np.isclose(hit.ours, np.mean(each)) and hit.ci_low < 60 and hit.ci_high > 95 and hit.between_seeds_sd > 20
    alone = rate_ci(cells[seeds[0].name("bam_adv")]["attacked"] != 0, cells[seeds[0].name("bam_adv")]["game"])
    assert alone[0] > 50  # seed 0 alone: clearly "most"
    assert seeds_rate_ci([(np.ones(20), np.repeat(np.arange(4), 5))] * 2) == (100.0, 100.0)
    gains = tables.defense_seeds_gains("MsPacman", Budget(), [0.05], "mask", seeds)
    restored = [100 * np.mean((c["recovered"] == 0) & (c["attacked"] == 1)) for c in cells.values()]
    assert np.isclose(gains[0.05][0], np.mean(restored)) and gains[0.05][1] > 0  # every seed restores some
    most, gain = table3_claims("MsPacman", df, gains)
    assert most.verdict == Verdict.INCONCLUSIVE and gain.verdict == Verdict.REPRODUCED
    assert all("over 3 seeds" in c.evidence for c in (most, gain))
    assert tables.defense_seeds_table("MsPacman", Budget(), [0.05], "mask", seeds[:1]).empty


def test_attention_over_seeds_averages_the_seeds_maps_and_the_claim_judges_on_them():
    """Synthetic attention cells on the same screens: one seed whose maps have high contrast (0.8) and two whose
    maps are flat (0.1). Seed 0 alone clears the contrast bar; over the three seeds the mean (~0.33) does not."""
    import numpy as np

    from barrel_lib.report.figures import HIST_BINS, attention_row, attention_seeds_row
    from barrel_lib.report.verdicts import CONTRAST, attention_claims

    rng = np.random.default_rng(4)
    games = np.repeat(np.arange(8), 16)

    def cell(contrast):
        c = np.clip(rng.normal(contrast, 0.05, len(games)), 0, 1)
        return {"contrast_per_state": c, "contrast_volume_per_state": c, "polarization_per_state": c / 2, "game": games,
                "polarization": 0.4, "share_below_0.1": 0.1, "share_above_0.9": 0.01, "median": 0.2,
                "hist": [1] * HIST_BINS, "n_values": HIST_BINS}

    cells = {0: cell(0.8), 1: cell(0.1), 2: cell(0.1)}
    row = attention_seeds_row(cells)
    each = [attention_row(c)["contrast"] for c in cells.values()]
    assert np.isclose(row["contrast"], np.mean(each)) and row["n_seeds"] == 3 and row["seeds"] == "0 1 2"
    assert row["contrast_ci_low"] < 0.15 and row["contrast_ci_high"] > 0.7  # it reaches the extreme seeds
    base = {"game": "MsPacman", "regime": "bam_adv", "states": "clean"}
    one = pd.DataFrame([{**base, **attention_row(cells[0])}])
    pooled = pd.DataFrame([{**base, "steps": PAPER_STEPS, **row}])
    alone, over = attention_claims("MsPacman", one)[0], attention_claims("MsPacman", one, pooled)[0]
    assert CONTRAST < 0.75 and alone.verdict == Verdict.REPRODUCED and over.verdict != Verdict.REPRODUCED
    assert "over 3 seeds" in over.evidence and "seeds" not in alone.evidence
