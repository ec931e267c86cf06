"""The budget chapter (issue 35): the run's points, the change along it with its own interval, and the words
that read the change against the paper's number, on synthetic samples."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from barrel_lib.analysis.tables import Budget
from barrel_lib.analysis.uncertainty import games_diff_ci
from barrel_lib.report import budget
from barrel_lib.report.budget import RUN_SERIES, TWIN_SERIES, Sample, change
from barrel_lib.report.findings import budget_findings, budget_play_findings


def test_the_chapter_follows_the_registrys_run_that_keeps_snapshots_beside_its_2m_twin():
    pts = budget.points("MsPacman", "bam_adv")
    assert pts[0] == budget.Point(2_000_000, "bam_adv", TWIN_SERIES)
    assert [p.steps for p in pts[1:]] == [2_000_000, 4_000_000, 6_000_000, 8_000_000, 10_000_000]
    assert pts[1].regime == "bam_adv-t10000000-at2000000" and pts[-1].regime == "bam_adv-t10000000"
    assert {p.series for p in pts[1:]} == {RUN_SERIES}
    assert "nature_adv-t10000000" in budget.page_agents("MsPacman", "bam_adv")  # Table 1's baselines at 10M
    with pytest.raises(ValueError, match="keeps snapshots"):
        budget.run_config("Breakout", "nature")


def test_a_change_between_two_agents_has_its_own_interval():
    rng = np.random.default_rng(0)
    low = Sample(rng.normal(100, 10, 30), np.arange(30))
    high = Sample(rng.normal(160, 10, 30), np.arange(30))
    d, lo, hi = change(low, high)
    assert 40 < lo < d < hi < 80
    same = change(low, Sample(low.values.copy(), low.groups))
    assert same[0] == 0 and same[1] < 0 < same[2]
    # per-state values resample whole games: one game of outliers widens the interval
    flags = np.r_[np.zeros(90), np.ones(10)]
    games = np.repeat(np.arange(10), 10)
    lo_g, hi_g = games_diff_ci(flags, games, np.zeros(100), games)
    lo_s, hi_s = games_diff_ci(flags, np.arange(100), np.zeros(100), np.arange(100))
    assert hi_g - lo_g > hi_s - lo_s


def rows(measure, values, paper=np.nan, bar=np.nan, claimed=None, half=5.0):
    return pd.DataFrame([{"game": "MsPacman", "measure": measure, "steps": s, "agent": a, "series": RUN_SERIES if run else TWIN_SERIES,
                          "run": run, "value": v, "ci_low": v - half, "ci_high": v + half, "paper": paper, "our_bar": bar,
                          "claimed": claimed, "digits": 1, "status": "ours"}
                         for (s, a, run), v in zip([(2_000_000, "twin", False), (2_000_000, "at2M", True), (4_000_000, "at4M", True)], values)])


def changes_of(measure, d, lo, hi, paper=np.nan, bar=np.nan, claimed=None, first=100.0):
    return pd.DataFrame([{"measure": measure, "paper": paper, "our_bar": bar, "claimed": claimed, "digits": 1,
                          "comparison": "along the run", "from_steps": 2_000_000, "to_steps": 4_000_000, "first": first,
                          "last": first + d, "change": d, "change_low": lo, "change_high": hi}])


def test_a_change_moves_toward_the_papers_number_away_from_it_or_not_clearly():
    pts = rows("clean score", [90, 100, 150], paper=1800)
    toward = budget_findings(pts, changes_of("clean score", 50, 30, 70, paper=1800))[0]
    assert "moves toward the paper's 1800" in toward and "outside the interval" in toward
    away = budget_findings(pts, changes_of("clean score", -50, -70, -30, paper=1800))[0]
    assert "moves away from the paper's 1800" in away
    unclear = budget_findings(pts, changes_of("clean score", 5, -10, 20, paper=1800))[0]
    assert "no clear move toward the paper's 1800" in unclear
    below = budget_findings(rows("clean score", [90, 100, 50], paper=20), changes_of("clean score", -50, -70, -30, paper=20))[0]  # the paper's number below
    assert "moves toward the paper's 20" in below
    past = budget_findings(rows("Reversed-TOP-1", [20, 25, 60], paper=30.73), changes_of("Reversed-TOP-1", 35, 20, 50, paper=30.73, first=25))[0]
    assert "moves past the paper's 30.73 (the last point's interval lies above it)" in past and "moves toward" not in past
    near = budget_findings(rows("Reversed-TOP-1", [20, 25, 32], paper=30.73), changes_of("Reversed-TOP-1", 7, 2, 12, paper=30.73, first=25))[0]
    assert "moves toward the paper's 30.73" in near  # its last interval [27, 37] holds the paper's number


def test_a_measure_without_the_papers_number_moves_toward_the_claimed_side_of_our_bar():
    pts = rows("kept", [1.2, 1.2, 0.9], bar=0.75, claimed="below", half=0.05)
    line = budget_findings(pts, changes_of("kept", -0.3, -0.4, -0.2, bar=0.75, claimed="below", first=1.2))[0]
    assert "moves toward the claimed side of our bar 0.75 (below)" in line and "(on the other side of our bar 0.75)" in line


def test_one_point_of_the_run_says_so_and_nothing_computed_names_the_command():
    pts = rows("clean score", [90, 100, 150], paper=1800).iloc[:2]
    assert "one point of the run so far" in budget_findings(pts, pd.DataFrame())[0]
    assert "--only beyond_budget" in budget_findings(pts.assign(status="not computed yet"), pd.DataFrame())[0]


def test_a_measure_that_does_not_move_at_all_says_so():
    pts = rows("Reversed-TOP-1 at eps 0.05", [0.0, 0.0, 0.0], paper=22.44, half=0.0)
    line = budget_findings(pts, changes_of("Reversed-TOP-1 at eps 0.05", 0.0, 0.0, 0.0, paper=22.44, first=0.0))[0]
    assert "changes by 0.0 [0.0, 0.0]: no change" in line and "moves away" not in line


def _play_rows(steps, series, agent, plain, rec):
    base = {"game": "MsPacman", "regime": agent, "eps": 0.01, "actions": "sampled", "steps": steps, "series": series,
            "status": "ours", "n": 30}
    return [{**base, "reading": "none (plain policy)", "mean": plain, "ci_low": plain - 50, "ci_high": plain + 50},
            {**base, "reading": "mask", "mean": rec[0], "ci_low": rec[0] - 50, "ci_high": rec[0] + 50,
             "over_plain": rec[0] / plain, "over_plain_low": rec[1], "over_plain_high": rec[2]}]


def test_recovery_in_play_along_the_run_reads_each_points_ratio_against_one_beside_its_reversed_top1():
    play = pd.DataFrame(_play_rows(2_000_000, TWIN_SERIES, "bam_adv", 500.0, (510.0, 0.9, 1.2))
                        + _play_rows(4_000_000, RUN_SERIES, "bam_adv-t10000000-at4000000", 400.0, (600.0, 1.2, 1.9)))
    points = pd.DataFrame([{"game": "MsPacman", "measure": "Reversed-TOP-1 at eps 0.01", "agent": "bam_adv-t10000000-at4000000",
                            "value": 62.4, "ci_low": 52.4, "ci_high": 68.7, "status": "ours"}])
    quiet = pd.DataFrame(_play_rows(4_000_000, RUN_SERIES, "bam_adv-t10000000-at4000000", 1300.0, (800.0, 0.5, 0.8))).assign(eps=np.nan)
    assert budget_play_findings(pd.concat([play, quiet], ignore_index=True), points)[1].endswith(
        "; with no attack mask x0.62 [0.50, 0.80] of the plain agent's: lowers the score.")  # recovery's own cost
    kept = play.assign(over_clean=[np.nan, 0.9, np.nan, 0.85], over_clean_low=[np.nan, 0.8, np.nan, 0.7],
                       over_clean_high=[np.nan, 1.0, np.nan, 1.0])
    assert "attacked, the recovered policy (mask) keeps x0.85 [0.70, 1.00] of its own unattacked score" in \
        budget_play_findings(kept, points)[1]
    lines = budget_play_findings(play, points)
    assert len(lines) == 2
    assert lines[0].startswith("- **2M steps, its 2M twin") and "no detectable change" in lines[0]
    assert "raises the score" in lines[1] and "reverses 62.4 [52.4, 68.7]% of successful attacks" in lines[1]
    assert "reverses" not in lines[0]  # the twin's Reversed-TOP-1 is not in the points given
    plain_only = budget_play_findings(play[play.reading == "none (plain policy)"])  # recovery not played yet
    assert len(plain_only) == 2 and plain_only[1].startswith("- **4M steps") and "400.0 [350.0, 450.0]" in plain_only[1]
    assert "--only beyond_budget" in budget_play_findings(play.iloc[0:0])[0]  # nothing computed: the command
    along = pd.concat([pd.DataFrame(_play_rows(s, RUN_SERIES, f"bam_adv-t10000000-at{s}", 1000.0, r)).assign(eps=np.nan, run=True)
                       for s, r in ((2_000_000, (680.0, 0.53, 0.86)), (4_000_000, (530.0, 0.41, 0.67)), (6_000_000, (430.0, 0.35, 0.52)))]
                      + [pd.DataFrame(_play_rows(2_000_000, TWIN_SERIES, "bam_adv", 1000.0, (780.0, 0.67, 0.92))).assign(eps=np.nan, run=False)],
                      ignore_index=True)
    trend = budget_play_findings(along)[-1]  # the twin is another run: not a point of the trend
    assert trend == ("- **Recovery's cost with no attack along the run (mask)**: 2M x0.68 [0.53, 0.86], 4M x0.53 [0.41, 0.67], "
                     "6M x0.43 [0.35, 0.52] of the plain agent's; the last point's interval lies below the first's: recovery "
                     "costs more the longer the agent is trained.")
    assert "intervals overlap" in budget_play_findings(along[along.steps <= 4_000_000])[-1]


def test_play_along_run_has_a_row_per_point_and_names_the_untrained_ones(tmp_path):
    from barrel_lib.analysis.tables import Budget

    df = budget.play_along_run("MsPacman", Budget(episodes=1, results_dir=tmp_path, cached_only=True))
    pts = budget.points("MsPacman", "bam_adv")
    assert set(df.steps) == {p.steps for p in pts}
    for p in pts:
        rows = df[(df.regime == p.regime) & (df.series == p.series)]
        if budget.shipped("MsPacman", p.regime):
            assert list(rows.reading) == ["none (plain policy)", "mask"] * 2  # no attack, then attacked
            assert rows.eps.isna().tolist() == [True, True, False, False]
            assert set(rows.status.astype(str)) == {"not computed yet"}  # an empty cache, cached-only: nothing played
        else:
            assert len(rows) == 1 and "not trained" in str(rows.status.iloc[0])


def test_recovery_in_play_along_the_run_becomes_a_panel_of_the_figure_against_one():
    play = pd.DataFrame(_play_rows(2_000_000, TWIN_SERIES, "bam_adv", 500.0, (510.0, 0.9, 1.2))
                        + _play_rows(4_000_000, RUN_SERIES, "bam_adv-t10000000-at4000000", 400.0, (600.0, 1.2, 1.9)))
    play["run"] = play.series == RUN_SERIES
    quiet = play.iloc[:2].assign(eps=np.nan)  # the unattacked rows are recovery's cost, not a point of the panel
    pd.testing.assert_frame_equal(budget.play_points(pd.concat([quiet, play], ignore_index=True)), budget.play_points(play))
    pts = budget.play_points(play)
    assert list(pts.measure.unique()) == ["in play at eps 0.01: mask over plain"]  # the plain rows are not points
    assert list(pts.value) == [510.0 / 500.0, 1.5] and list(pts.ci_low) == [0.9, 1.2] and set(pts.our_bar) == {1.0}
    assert list(pts.run) == [False, True]
    from barrel_lib.report.figures import budget_figure

    budget_figure(pts)  # draws from these columns alone
    pending = play.assign(status="not computed yet")
    assert set(budget.play_points(pending).status) == {"not computed yet"} and "value" not in budget.play_points(pending)


def test_the_command_line_computes_the_notebooks_measures_and_names_an_unknown_one(capsys):
    """`python -m barrel_lib.report.budget` is the notebook's call with its parameters cell's defaults: the same
    rows as budget_samples given those values; a misspelt measure is an error listing the real ones."""
    from barrel_lib.report.params import defaults

    with pytest.raises(SystemExit):
        budget.main(["--cached-only", "--measure", "Reversed-TOP-1 at eps 0.5"])
    assert "Reversed-TOP-1 at eps 0.05" in capsys.readouterr().err
    name = "Reversed-TOP-1 at eps 0.05"
    got = budget.main(["--cached-only", "--measure", name])
    d = defaults("budget")
    b = Budget(episodes=d["episodes"], pgd_steps=d["pgd_steps"], max_steps=d["max_steps"],
               attacked_max_steps=d["attacked_max_steps"], cached_only=True)
    want, _ = budget.budget_samples(d["game"], b, replace(b, episodes=d["state_episodes"], max_states=d["max_states"]),
                                    d["regime"], which=[name])
    assert set(got["measure"]) == {name}
    assert got["agent"].tolist() == want["agent"].tolist()
    pd.testing.assert_series_equal(got["value"], want["value"], check_names=False)
    assert got["shown"].notna().sum() == want["value"].notna().sum()
