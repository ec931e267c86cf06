import numpy as np
import pytest
import pandas as pd

from barrel_lib.training.reference import gap_over_training, lr_left, parity_summary, zoo_curve


def test_the_learning_rate_left_runs_down_linearly_over_each_budget():
    assert lr_left(0, 2e6) == 1.0 and lr_left(1e6, 2e6) == 0.5 and lr_left(3e6, 2e6) == 0.0
    assert lr_left(1e6, 1e7) == 0.9


def test_the_gap_to_the_zoo_weights_our_windows_by_their_games_and_divides_by_the_zoo():
    z = zoo_curve("Breakout")
    around = z[(z.timesteps > 400_000) & (z.timesteps <= 600_000)].score.mean()
    curve = pd.DataFrame({"timesteps": [450_000, 550_000, 950_000], "score": [10.0, 20.0, 99.0], "games": [1, 3, 5]})
    gap = gap_over_training("Breakout", curve, 2e6, points=(500_000, 1_000_000))
    first = gap.iloc[0]
    assert first.steps == 500_000 and np.isclose(first.ours_training, 17.5)  # (10 + 3 * 20) / 4
    assert np.isclose(first.zoo_evaluation, around) and np.isclose(first.ours_over_zoo, 17.5 / around)
    assert first.our_lr_left == 0.75 and first.zoo_lr_left == 0.95
    assert np.isclose(gap.iloc[1].ours_training, 99.0)


def test_the_parity_summary_is_none_before_the_benchmark_ran_and_per_arm_after(tmp_path):
    assert parity_summary(tmp_path / "learning_parity_Breakout.csv") is None
    rows = [dict(arm="stock", timesteps=t, score=t / 1000) for t in range(10_000, 100_001, 10_000)]
    rows += [dict(arm="ours", timesteps=t, score=1.0) for t in range(10_000, 100_001, 10_000)]
    path = tmp_path / "learning_parity_Breakout.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    s = parity_summary(path).set_index("arm")
    assert list(s.index) == ["stock", "ours"] and s.loc["stock", "games"] == 10
    assert np.isclose(s.loc["stock", "last_20_games"], 55.0) and s.loc["ours", "last_20_games"] == 1.0
    assert np.isclose(s.loc["stock", "to_20k"], 15.0) and np.isclose(s.loc["stock", "to_100k"], 95.0)
    from barrel_lib.training.reference import parity_finding

    assert "stock learns faster throughout" in parity_finding("Breakout", parity_summary(path))
    alike = pd.DataFrame(rows).assign(score=lambda d: np.where(d.arm == "ours", d.timesteps / 1000 * 1.1, d.timesteps / 1000))
    alike.to_csv(path, index=False)
    assert "learn alike" in parity_finding("Breakout", parity_summary(path))
    three = pd.concat([alike, pd.DataFrame(rows).query("arm == 'ours'").assign(arm="ours-no-fire")])
    three.to_csv(path, index=False)
    lines = parity_finding("Breakout", parity_summary(path)).splitlines()
    assert len(lines) == 2 and "learn alike" in lines[0] and "(`ours-no-fire`): stock learns faster" in lines[1]


def test_human_normalized_scores_put_random_at_zero_and_human_at_one():
    from barrel_lib.training.reference import human_normalized

    assert np.allclose(human_normalized("MsPacman", [307.3, 6951.6]), [0.0, 1.0])
    assert np.isclose(human_normalized("Breakout", 30.5), 1.0)
    with pytest.raises(ValueError, match="Pong"):
        human_normalized("Pong", 1.0)


def test_the_pooled_rows_of_table_2_normalize_the_committed_cells():
    from barrel_lib.method.decide import Setting
    from barrel_lib.training.reference import human_normalized
    from barrel_lib.analysis.tables import Budget, pooled_rewards, reward_cell

    pooled = pooled_rewards(games=["MsPacman"], actions=["sampled"]).set_index(["regime", "env"])
    cell = reward_cell("MsPacman", "bam_adv", Setting(), "sampled", Budget(cached_only=True))
    row = pooled.loc[("bam_adv", "default")]
    assert row.games == "MsPacman" and row.n_games == 1
    assert np.isclose(row["mean"], human_normalized("MsPacman", cell["scores"]).mean())
    assert row.iqm_low <= row.iqm <= row.iqm_high


def test_the_gap_findings_tell_an_early_gap_from_one_that_opens_with_the_schedule():
    from barrel_lib.training.reference import gap_findings

    rows = lambda ratios: pd.DataFrame({"steps": [250_000, 500_000, 2_000_000], "ours_over_zoo": ratios,
                                        "our_lr_left": [0.875, 0.75, 0.0], "zoo_lr_left": [0.975, 0.95, 0.8]})
    gap = pd.concat([rows([0.7, 0.8, 0.5]).assign(game="Breakout", regime="nature"),
                     rows([1.1, 1.0, 0.7]).assign(game="MsPacman", regime="nature"),
                     rows([0.6, 0.7, 0.3]).assign(game="Breakout", regime="nature_adv")])
    early, late, attacked = gap_findings(gap)
    assert "0.75 of the zoo up to 500,000" in early and "something besides the schedule" in early
    assert "1.05 of the zoo" in late and "opens as our schedule anneals" in late and "0.70 at 2,000,000" in late
    assert "PGD example" not in early + late  # the plain regimes' training games are clean
    assert "`nature_adv`: 0.65 of the zoo" in attacked and "every 10th observation batch" in attacked
