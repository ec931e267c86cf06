"""The rules every claim is judged by (issue 36), on synthetic numbers: a clear difference, a clear absence, a
spanning interval, a zero baseline; and the tally counts claims of the paper only."""

import numpy as np
import pandas as pd
import pytest

from barrel_lib.report.verdicts import (Claim, Verdict, all_of, any_of, games_needed, in_interval, judge,
                                        judge_no_cost, recovery_gain, table3_claims, tally)


@pytest.mark.parametrize("low,high,bar,side,want", [
    (1.1, 2.0, 1.0, "above", Verdict.REPRODUCED),  # a clear difference
    (0.3, 0.8, 1.0, "above", Verdict.CONTRADICTED),
    (0.9, 1.9, 1.0, "above", Verdict.INCONCLUSIVE),  # a spanning interval
    (0.0, 0.0, 0.0, "above", Verdict.CONTRADICTED),  # a gain measured as exactly none
    (-50, -10, 0.0, "below", Verdict.REPRODUCED),
    (-10, 40, 0.0, "below", Verdict.INCONCLUSIVE),
    (float("nan"), 1.0, 0.0, "above", Verdict.INCONCLUSIVE)])
def test_judge_reads_the_interval_against_the_bar(low, high, bar, side, want):
    assert judge(low, high, bar, side) == want


def test_a_claim_of_no_cost_needs_its_margin_and_is_contradicted_by_a_clear_loss():
    assert judge_no_cost(-3, 5, margin=10) == Verdict.REPRODUCED  # a clear absence of a loss beyond the margin
    assert judge_no_cost(-30, 5, margin=10) == Verdict.INCONCLUSIVE
    assert judge_no_cost(-30, -1, margin=50) == Verdict.CONTRADICTED  # the cost's interval excludes 0


def test_claims_over_settings_combine_strictly_and_existence_claims_by_any():
    R, C, I = Verdict.REPRODUCED, Verdict.CONTRADICTED, Verdict.INCONCLUSIVE
    assert all_of([R, R]) == R and all_of([R, I]) == I and all_of([R, C, I]) == C and all_of([]) == Verdict.NOT_TRAINED
    assert any_of([C, R]) == R and any_of([C, I]) == I and any_of([C, C]) == C
    T = Verdict.NOT_TRAINED  # the settings not judged yet: they decide unless a judged one already does
    assert all_of([R, R], T) == T and all_of([R, C], T) == C and all_of([], Verdict.NOT_COMPUTED) == Verdict.NOT_COMPUTED
    assert any_of([C, C], T) == T and any_of([C, R], T) == R


def test_games_needed_grows_as_the_effect_shrinks():
    assert games_needed(10, 1.4, 0.95, 1.95, 1.0) == int(np.ceil(10 * (0.45 / 0.4) ** 2))  # the reach toward the bar
    assert games_needed(10, 1.4, 0.95, 1.95, 1.0) < games_needed(10, 1.2, 0.75, 1.75, 1.0)
    # a skewed interval that still holds the bar asks for more games than it has (the recovery-in-play page's
    # SpaceInvaders mask row, x0.74 [0.52, 1.01] over 30 games: its half-width alone would ask for 27)
    assert games_needed(30, 0.74, 0.52, 1.01, 1.0) == int(np.ceil(30 * (0.27 / 0.26) ** 2)) > 30
    assert games_needed(30, 1.3, 0.95, 1.4, 1.0) > 30  # the bar below the estimate: the lower side
    assert games_needed(10, 1.0, 0.5, 1.5, 1.0) is None  # no effect: no number of games decides it
    assert in_interval(1.36, 0.95, 1.95) == "yes" and in_interval(4.2, 0.95, 1.95) == "no" and in_interval(float("nan"), 0, 1) == ""


def cell(clean, attacked, recovered, games):
    return {"clean": clean, "attacked": attacked, "recovered": recovered, "game": games}


def test_recoverys_gain_is_paired_by_state_and_zero_when_it_changes_nothing():
    games = [0] * 5 + [1] * 5
    clean, attacked = [1] * 10, [2] * 10
    nothing = recovery_gain(cell(clean, attacked, attacked, games))
    assert nothing == (0.0, 0.0, 0.0)
    half = recovery_gain(cell(clean, attacked, [1, 2] * 5, games))
    assert half[0] == 50.0 and half[1] <= 50.0 <= half[2]


def test_table3_recovery_claim_is_reproduced_where_some_epsilon_restores_and_the_paper_gain_is_beside_it():
    t3 = pd.DataFrame([{"metric": m, "eps": e, "ours": o, "ci_low": o - 1, "ci_high": o + 1, "paper": p, "status": "ours"}
                       for e, o, p in ((0.01, 90.0, 74.0), (0.05, 100.0, 100.0)) for m in ("successful_attacks",)] +
                      [{"metric": "reversed_top1", "eps": e, "ours": 10.0, "ci_low": 9, "ci_high": 11, "paper": 30.0, "status": "ours"}
                       for e in (0.01, 0.05)])
    most, gain = table3_claims("MsPacman", t3, {0.01: (9.7, 7.1, 13.4), 0.05: (0.0, 0.0, 0.0)})
    assert most.verdict == Verdict.REPRODUCED
    assert gain.verdict == Verdict.REPRODUCED and "eps 0.05 0.0 [0.0, 0.0] points (paper 30): contradicted" in gain.evidence
    _, none = table3_claims("MsPacman", t3, {0.01: (0.0, 0.0, 0.0), 0.05: (0.0, 0.0, 0.0)})
    assert none.verdict == Verdict.CONTRADICTED


def test_the_tally_counts_claims_of_the_paper_and_not_controls():
    rows = [Claim("a", "p", Verdict.REPRODUCED, "").row(), Claim("a (argmax control)", "p", Verdict.CONTRADICTED, "", counted=False).row(),
            Claim("b", "p", Verdict.INCONCLUSIVE, "").row()]
    assert tally(pd.DataFrame(rows)) == {"reproduced": 1, "inconclusive": 1}


def test_readings_states_no_result_copied_from_a_page():
    """The readings page says how a number is computed, never the number: an interval copied from a page goes stale
    (it gave Table 1 MsPacman as x1.48 [1.15, 1.87] long after the table said otherwise)."""
    import re

    from barrel_lib.core.paths import REPO_ROOT

    text = (REPO_ROOT / "book" / "readings.md").read_text()
    copied = re.findall(r"x?\d+\.\d+ \[\d+\.\d+, \d+\.\d+\]", text)
    assert not copied, copied


def test_the_intros_conclusion_groups_each_claim_by_the_papers_sections_and_games():
    import pandas as pd

    from barrel_lib.report.answer import claim_grid, conclusion, verdict_figure

    df = pd.DataFrame({"claim": ["Table 3, Breakout: recovery restores", "Table 3, MsPacman: recovery restores",
                                 "Training: BAM adds parameters", "Table 1, MsPacman: recovery wins (argmax: the control)",
                                 "Method, MsPacman bam_adv: maps are polarized"],
                       "verdict": ["contradicted", "reproduced", "reproduced", "inconclusive", "reproduced"],
                       "counted": ["yes", "yes", "yes", "no (control)", "yes"]})
    grid = claim_grid(df)
    assert list(grid.section) == ["Training", "Method", "Table 3", "Table 3"]  # the paper's order, controls left out
    assert grid[grid.section == "Method"].game.item() == "MsPacman"
    lines = conclusion(df)
    assert lines[2] == "**Table 3: attack and recovery on states.** Recovery restores: contradicted (Breakout); reproduced (MsPacman)."
    assert lines[0].endswith("BAM adds parameters: reproduced.")
    assert len(verdict_figure(df).axes[0].patches) == 4


def test_the_papers_numbers_are_shown_as_it_prints_them():
    from barrel_lib.report.verdicts import paper_number

    assert [paper_number(x) for x in (0.045, 34.627, 100.0, 7.670000001)] == ["0.045", "34.627", "100", "7.67"]


def test_a_table3_not_computed_for_a_shipped_agent_says_so_and_an_unshipped_one_is_not_trained(monkeypatch):
    """A quick build runs Table 3 on one game: the other games' claims are not computed, not untrained."""
    from barrel_lib.analysis import tables
    from barrel_lib.report.verdicts import Verdict

    monkeypatch.setattr(tables, "shipped", lambda game, regime: game == "MsPacman")
    assert {c.verdict for c in table3_claims("MsPacman", None, {})} == {Verdict.NOT_COMPUTED}
    assert {c.verdict for c in table3_claims("Breakout", None, {})} == {Verdict.NOT_TRAINED}


def test_the_claims_page_rows_of_where_recovery_might_pay_read_each_ratio_against_one(tmp_path):
    """pays_rows on synthetic tables: a ratio whose interval lies above 1 raises the score, one that spans 1 is no
    detectable change (with the games it would need), a zero baseline is not measurable; the suite's worst case
    and the robust-RL share of clean score each get their row."""
    from barrel_lib.analysis.beyond import WORST
    from barrel_lib.analysis.results import Tables

    ours = {"status": "ours", "n": 30}
    pd.DataFrame([{**ours, "game": "MsPacman", "regime": "bam_adv", "eps": 0.01, "actions": "sampled", "reading": "mask",
                   "mean": 300.0, "over_plain": 1.5, "over_plain_low": 1.2, "over_plain_high": 1.9},
                  {**ours, "game": "Breakout", "regime": "bam_adv", "eps": 1 / 255, "actions": "sampled", "reading": "mask",
                   "mean": 10.0, "over_plain": 1.1, "over_plain_low": 0.8, "over_plain_high": 1.4, "over_random": 0.5,
                   "over_random_low": 0.3, "over_random_high": 0.8},
                  {**ours, "game": "SpaceInvaders", "regime": "bam_adv", "eps": 0.01, "actions": "sampled", "reading": "mask",
                   "mean": 0.0, "over_plain": np.nan, "over_plain_low": np.nan, "over_plain_high": np.nan},
                  {**ours, "game": "Breakout", "regime": "bam_adv", "eps": 0.01, "actions": "sampled", "reading": "literal-skip",
                   "mean": 0.5, "ci_low": 0.27, "ci_high": 0.77, "over_plain": np.nan, "over_plain_low": np.nan,
                   "over_plain_high": np.nan},
                  {**ours, "game": "MsPacman", "regime": "bam_adv", "eps": np.nan, "actions": "sampled", "reading": "mask",
                   "mean": 600.0, "over_plain": 0.8, "over_plain_low": 0.7, "over_plain_high": 0.9}]
                 ).to_csv(tmp_path / "beyond_play_small_eps.csv", index=False)
    pd.DataFrame([{"status": "ours", "game": "MsPacman", "regime": "bam_adv", "eps": 0.01, "attack": WORST,
                   "successful_attacks": 95.0, "success_low": 93.0, "success_high": 97.0, "kept_recovered": 4.0,
                   "kept_low": 3.0, "kept_high": 5.0}]).to_csv(tmp_path / "beyond_suite.csv", index=False)
    pd.DataFrame([{**ours, "game": "MsPacman", "regime": "bam_adv", "eps": 1 / 255, "attack": "PGD-10", "mean": 400.0,
                   "over_clean": 0.5, "over_clean_low": 0.4, "over_clean_high": 0.6}]).to_csv(tmp_path / "beyond_robust_rl_scores.csv", index=False)
    along = {**ours, "game": "MsPacman", "eps": 0.01, "actions": "sampled", "reading": "mask", "mean": 900.0}
    pd.DataFrame([{**along, "regime": "bam_adv-t10000000-at4000000", "steps": 4_000_000, "run": True, "over_plain": 0.9,
                   "over_plain_low": 0.7, "over_plain_high": 0.95},
                  {**along, "regime": "bam_adv", "steps": 2_000_000, "run": False, "over_plain": 1.5,  # the twin: its row
                   "over_plain_low": 1.2, "over_plain_high": 1.9}]).to_csv(tmp_path / "beyond_budget_play_MsPacman.csv", index=False)  # is beyond_play's
    from barrel_lib.analysis.beyond import WHITE_BOX

    transfer = {**ours, "game": "MsPacman", "regime": "bam_adv", "eps": 0.05, "reading": "mask", "mean": 500.0}
    pd.DataFrame([{**transfer, "source": WHITE_BOX, "over_plain": 1.5, "over_plain_low": 1.2, "over_plain_high": 1.9},
                  {**transfer, "source": "nature", "over_plain": 1.0, "over_plain_low": 0.8, "over_plain_high": 1.2},
                  {**transfer, "game": "Breakout", "source": "nature", "mean": 0.8, "ci_low": 0.4, "ci_high": 1.1,
                   "over_plain": np.nan, "over_plain_low": np.nan, "over_plain_high": np.nan},  # above a plain 0
                  {**transfer, "game": "Breakout", "source": "nature_adv", "mean": 0.0, "ci_low": 0.0, "ci_high": 0.0,
                   "over_plain": np.nan, "over_plain_low": np.nan, "over_plain_high": np.nan}]  # 0 against 0: no row
                 ).to_csv(tmp_path / "beyond_transfer_scores.csv", index=False)
    from barrel_lib.report.findings import pays_rows

    rows = pays_rows(Tables(tmp_path))
    by = {r["question"]: r["finding"] for r in rows}
    assert len(rows) == 10  # the zero-baseline rows whose own score is 0 too have no ratio: no row
    assert by["Recovery under a transfer attack from nature, Breakout, eps 0.05"] == \
        "0.80 [0.40, 1.10] against the plain agent's mean of 0 (no ratio; its interval lies above 0): raises the score"
    assert not any("from nature_adv, Breakout" in q for q in by)
    # the white-box rows of the transfer page are its comparison, not a transfer from an agent called "white-box"
    assert by["Recovery under the white-box attack (the transfer rows' comparison), MsPacman, eps 0.05"].endswith("raises the score")
    assert "no detectable change" in by["Recovery under a transfer attack from nature, MsPacman, eps 0.05"]
    assert by["Recovery in play, Breakout, eps 0.01 (sampled, literal-skip): does it raise the score?"] == \
        "0.50 [0.27, 0.77] against the plain agent's mean of 0 (no ratio; its interval lies above 0): raises the score"
    assert by["Recovery in play, MsPacman, no attack (sampled, mask): what does it cost with no attack?"].endswith("lowers the score")
    along = by["Recovery in play along the run, MsPacman BAM-CNN-Adv., 10M-step run at 4M steps, eps 0.01 (sampled, mask): "
               "does it raise the score?"]
    assert along.endswith("lowers the score")  # its interval lies below 1
    assert by["Recovery in play, MsPacman, eps 0.01 (sampled, mask): does it raise the score?"].endswith("raises the score")
    breakout = by["Recovery in play, Breakout, eps 1/255 (sampled, mask): does it raise the score?"]
    assert "no detectable change" in breakout and "games" in breakout
    assert breakout.endswith("; the recovered score is x0.50 [0.30, 0.80] of random play's, below random play")
    assert by["Worst of the attack suite, MsPacman BAM-CNN-Adv., eps 0.01"] == "95.0% [93.0, 97.0] of actions changed; recovery keeps 4.0% [3.0, 5.0]"
    assert "x0.50 [0.40, 0.60]" in by["Robust-RL protocol (PGD-10), MsPacman BAM-CNN-Adv., eps 1/255: how much of the clean score is left?"]


def test_the_claims_table_writes_whole_numbers_exactly_and_never_in_exponent_form():
    from barrel_lib.report.book import claim_number

    assert [claim_number(x) for x in (1993.0, 2246416.0, 1.394, 0.045, 0.00356, 559.72, 12345.6)] == \
        ["1,993", "2,246,416", "1.39", "0.045", "0.00356", "560", "12,346"]


def test_the_committed_claims_pages_state_the_numbers_the_committed_cells_give(tmp_path):
    """Rendered again from ``data/results``, the claims and findings pages read as committed: a number on them that
    its cells no longer give (a rule or a format changed, a cell recomputed) fails here, not in a reader's hands."""
    import shutil

    from barrel_lib.analysis.results import RESULTS_DIR
    from barrel_lib.core.paths import REPO_ROOT
    from barrel_lib.report.book import claims_page

    pages = REPO_ROOT / "book" / "pages"
    shutil.copytree(pages, tmp_path / "pages")
    claims_page(tmp_path / "pages" / "claims.md", RESULTS_DIR)
    for name in ("claims.md", "findings.md"):
        assert (tmp_path / "pages" / name).read_text() == (pages / name).read_text(), \
            f"book/pages/{name} is out of date: run `make book` (or `python -m barrel_lib.book --no-html`) and commit it"


def test_the_suite_findings_name_pgd40_once_where_it_is_strongest_and_count_where_the_suite_beats_it():
    """Two synthetic agent-epsilon pairs: one where PGD-40 is the strongest attack (no gap, named once as the
    paper's), one where PGD-100 changes 9 points more actions (counted, named as the largest gap)."""
    from barrel_lib.analysis.beyond import WORST
    from barrel_lib.report.findings import suite_findings

    def pair(eps, values):
        return [{"status": "ours", "game": "MsPacman", "regime": "bam_adv", "eps": eps, "attack": a, "successful_attacks": v,
                 "success_low": v - 1, "success_high": v + 1} for a, v in values.items()]

    df = pd.DataFrame(pair(0.01, {"PGD-10": 60.0, "PGD-40": 89.0, "PGD-100": 98.0, WORST: 98.0})
                      + pair(0.05, {"PGD-10": 90.0, "PGD-40": 100.0, "PGD-100": 100.0, WORST: 100.0}))
    lines = suite_findings(df)
    assert lines[0].startswith("- **The paper's PGD-40 against the worst of the suite**: in 1 of 2 agent-epsilon pairs")
    assert "MsPacman BAM-CNN-Adv. at 0.01, 89.0% against 98.0%" in lines[0] and "PGD-100 in 1" in lines[0]
    assert "(strongest single: PGD-100 98.0%, PGD-40 89.0%)" in lines[1]
    assert "(strongest single: PGD-40, the paper's, 100.0%)" in lines[1] and "PGD-40 100.0%, PGD-40" not in lines[1]


def test_recovery_in_play_findings_say_what_the_attack_takes_from_the_plain_agent():
    from barrel_lib.report.findings import play_findings

    base = {"status": "ours", "game": "MsPacman", "eps": 1 / 255, "actions": "sampled", "n": 30}
    rows = [{**base, "regime": "bam_adv", "reading": "none (plain policy)", "mean": 725.0,
             "over_clean": 0.93, "over_clean_low": 0.85, "over_clean_high": 1.02},
            {**base, "regime": "bam_adv", "reading": "mask", "mean": 740.0, "over_plain": 1.02, "over_plain_low": 0.9,
             "over_plain_high": 1.15},
            {**base, "regime": "nature_adv", "reading": "none (plain policy)", "mean": 500.0,
             "over_clean": 0.6, "over_clean_low": 0.5, "over_clean_high": 0.7}]
    answer, line = play_findings(pd.DataFrame(rows))
    assert answer == ("- **Where recovery pays in play, over the 1 attacked recovered cells computed**: it raises the score "
                      "over the plain agent's in 0, shows no detectable change in 1 and lowers it in 0.")
    assert "keeps x0.93 [0.85, 1.02] of its clean score (no detectable cost of the attack)" in line
    assert "x0.60" not in line  # the baseline's headroom is not the recovered agent's
    rows[0].update(over_clean=0.5, over_clean_low=0.4, over_clean_high=0.6)
    assert "(the attack lowers its clean score)" in play_findings(pd.DataFrame(rows))[1]
    only_plain = play_findings(pd.DataFrame(rows[:1]))  # nothing recovered yet: what the attack takes, alone
    assert len(only_plain) == 1 and "of its clean score" in only_plain[0] and "mask" not in only_plain[0]
    quiet = [{**rows[0], "eps": np.nan, "over_clean": np.nan}, {**rows[1], "eps": np.nan, "over_plain": 0.8,
                                                                "over_plain_low": 0.7, "over_plain_high": 0.9}]
    _, first, second = play_findings(pd.DataFrame(quiet + rows))  # no attack first: recovery's own cost
    assert first.startswith("- **MsPacman, no attack, sampled**: recovery's cost where there is nothing to recover: mask x0.80")
    assert first.endswith("lowers the score.") and second.startswith("- **MsPacman, eps 1/255, sampled**")
    assert "unattacked" not in second  # the recovered attacked row carries no over_clean here
    rows[1].update(over_clean=0.9, over_clean_low=0.8, over_clean_high=1.0)
    assert "; attacked, the recovered policy (mask) keeps x0.90 [0.80, 1.00] of its own unattacked score; attacked, the plain" \
        in play_findings(pd.DataFrame(rows))[1]
    rows[1].update(over_random=1.1, over_random_low=0.7, over_random_high=1.6)  # a gain that stops at the floor
    assert ("mask x1.02 [0.90, 1.15] of the plain agent's: no detectable change (the observed effect would need about"
            in play_findings(pd.DataFrame(rows))[1])
    assert "; the recovered score is x1.10 [0.70, 1.60] of random play's, not distinguishable from random play; attacked, the recovered" \
        in play_findings(pd.DataFrame(rows))[1]
    assert play_findings(pd.DataFrame(quiet[:1] + rows))[1].startswith("- **MsPacman, eps 1/255")  # no recovered clean row


def test_the_play_page_answers_where_recovery_pays_over_every_attacked_recovered_cell():
    """play_answer counts the attacked recovered rows by their ratio's verdict (a raise over a plain score of 0
    counts as a raise) and says where each raise stands against random play; clean and plain rows do not count."""
    from barrel_lib.report.findings import play_answer

    base = {"status": "ours", "regime": "bam_adv", "actions": "sampled", "n": 30}
    nan = np.nan
    rows = pd.DataFrame([
        {**base, "game": "Breakout", "eps": 1 / 255, "reading": "literal-skip", "mean": 1.2, "ci_low": 0.7, "over_plain": 6.2,
         "over_plain_low": 2.8, "over_plain_high": 23.1, "over_random": 1.1, "over_random_low": 0.6, "over_random_high": 2.1},
        {**base, "game": "Breakout", "eps": 0.01, "reading": "literal-skip", "mean": 0.5, "ci_low": 0.27, "over_plain": nan,
         "over_plain_low": nan, "over_plain_high": nan, "over_random": 0.44, "over_random_low": 0.2, "over_random_high": 0.8},
        {**base, "game": "Breakout", "eps": 0.01, "reading": "mask", "mean": 0.0, "ci_low": 0.0, "ci_high": 0.0, "over_plain": nan,
         "over_plain_low": nan, "over_plain_high": nan},  # 0 against 0: no change measured
        {**base, "game": "MsPacman", "eps": 0.01, "reading": "mask", "actions": "argmax", "mean": 500.0, "ci_low": 400.0,
         "over_plain": 0.6, "over_plain_low": 0.5, "over_plain_high": 0.8},
        {**base, "game": "MsPacman", "eps": nan, "reading": "mask", "mean": 600.0, "ci_low": 500.0, "over_plain": 0.8,
         "over_plain_low": 0.7, "over_plain_high": 0.9},  # no attack: recovery's cost, not a cell of the answer
        {**base, "game": "MsPacman", "eps": 0.01, "reading": "none (plain policy)", "mean": 700.0, "ci_low": 600.0},
        {**base, "game": "MsPacman", "eps": 0.01, "reading": "mask", "status": "not computed yet", "mean": nan}])
    assert play_answer(rows) == (
        "- **Where recovery pays in play, over the 4 attacked recovered cells computed**: it raises the score over the "
        "plain agent's in 2 (Breakout literal-skip at eps 1/255: not distinguishable from random play; Breakout literal-skip "
        "at eps 0.01: below random play), shows no detectable change in 1 and lowers it in 1.")
    assert play_answer(rows[rows.eps.isna()]) is None
    from barrel_lib.report.findings import ratio_effect

    zero = rows.iloc[2].copy()
    assert ratio_effect(zero, "over_plain", 30, "the plain agent's") == \
        "0 in every game against the plain agent's mean of 0: no change measurable"


def test_a_ratios_words_and_its_verdict_are_one_reading():
    """ratio_effect says "raises" exactly where ratio_verdict is REPRODUCED, "lowers" where CONTRADICTED, also
    against a plain score of 0 (no ratio: the recovered score's own interval decides)."""
    from barrel_lib.report.findings import ratio_effect
    from barrel_lib.report.verdicts import Verdict, ratio_verdict

    nan = float("nan")
    rows = [dict(over_plain=1.5, over_plain_low=1.2, over_plain_high=1.9, mean=9.0, ci_low=7.0, ci_high=11.0),
            dict(over_plain=0.5, over_plain_low=0.3, over_plain_high=0.8, mean=3.0, ci_low=2.0, ci_high=4.0),
            dict(over_plain=1.0, over_plain_low=0.7, over_plain_high=1.4, mean=6.0, ci_low=4.0, ci_high=8.0),
            dict(over_plain=nan, over_plain_low=nan, over_plain_high=nan, mean=0.5, ci_low=0.27, ci_high=0.77),
            dict(over_plain=nan, over_plain_low=nan, over_plain_high=nan, mean=0.0, ci_low=0.0, ci_high=0.0),
            dict(over_plain=nan, over_plain_low=nan, over_plain_high=nan, mean=0.1, ci_low=0.0, ci_high=0.3)]
    got = [ratio_verdict(pd.Series(r), "over_plain") for r in rows]
    assert got == [Verdict.REPRODUCED, Verdict.CONTRADICTED, Verdict.INCONCLUSIVE, Verdict.REPRODUCED,
                   Verdict.INCONCLUSIVE, Verdict.INCONCLUSIVE]
    for r, v in zip(rows, got):
        words = ratio_effect(pd.Series(r), "over_plain", 30)
        assert words.endswith("raises the score") == (v == Verdict.REPRODUCED), words
        assert ("lowers the score" in words) == (v == Verdict.CONTRADICTED), words


def test_recovery_gain_on_states_reads_more_fewer_or_no_clear_difference_by_its_interval():
    """A state row's paired gain is judged against 0: clearly more clean actions where its interval lies above,
    fewer where below, no clear difference where it straddles, the same actions where recovery changed none;
    the transfer page's claims-page row counts each kind over its source-epsilon pairs."""
    from barrel_lib.report.findings import gain_effect, transfer_state_rows

    base = dict(game="MsPacman", regime="bam_adv", status="ours", successful_attacks=50.0, success_low=45.0,
                success_high=55.0, kept_recovered=60.0, kept_low=55.0, kept_high=65.0)
    rows = [dict(base, eps=0.05, source="nature_adv", recovery_gain=10.0, gain_low=6.0, gain_high=14.0),
            dict(base, eps=0.01, source="nature_adv", recovery_gain=-6.0, gain_low=-9.5, gain_high=-2.3),
            dict(base, eps=0.1, source="nature", recovery_gain=3.1, gain_low=-7.0, gain_high=13.4),
            dict(base, eps=0.5, source="white-box (the target itself)", recovery_gain=0.0, gain_low=0.0, gain_high=0.0)]
    assert [gain_effect(pd.Series(r))[0].split(":")[0] for r in rows] == [
        "clearly more than without", "fewer than without", "no clear difference from without", "the same actions as without"]
    assert gain_effect(pd.Series(base)) == []  # a table written before the gain was says nothing of it
    (row,) = transfer_state_rows(pd.DataFrame(rows))
    assert row["finding"] == ("clearly more: nature_adv at 0.05 (+10.0 [+6.0, +14.0] points); "
                              "fewer: nature_adv at 0.01 (-6.0 [-9.5, -2.3] points); "
                              "no clear difference in 2 of 4 source-epsilon pairs (in 1 of them recovery changes no action)")


def test_transfer_findings_read_each_recovered_row_against_the_plain_policy_and_random_play():
    """In games, each recovered row's ratio over the plain policy under the same attack, and where its score stands
    against random play in the same games (a gain may stop at that floor); random play's own row is no source."""
    from barrel_lib.report.findings import transfer_findings

    white = dict(game="SpaceInvaders", regime="bam_adv", eps=0.05, source="white-box (the target itself)", status="ours", n=30)
    rows = [dict(white, reading="none (plain policy)", mean=30.0, ci_low=20.0, ci_high=40.0,
                 over_random=0.18, over_random_low=0.12, over_random_high=0.26),
            dict(white, reading="mask", mean=160.0, ci_low=124.0, ci_high=198.0, over_plain=5.2, over_plain_low=3.6,
                 over_plain_high=7.6, over_random=0.96, over_random_low=0.71, over_random_high=1.3),
            dict(game="SpaceInvaders", regime="random", reading="uniform random actions", status="ours", n=30,
                 mean=165.0, ci_low=140.0, ci_high=190.0)]
    (line,) = transfer_findings(pd.DataFrame({"status": []}), pd.DataFrame(rows))
    assert line == ("- **SpaceInvaders in games (eps 0.05)**: recovery mask, white-box (the target itself): x5.20 [3.60, 7.60] "
                    "of the plain agent's: raises the score (the recovered score is x0.96 [0.71, 1.30] of random play's, "
                    "not distinguishable from random play).")


def test_the_agents_line_counts_the_10m_agents_shipped_and_reads_scores_only_of_those_with_clean_games(tmp_path, monkeypatch):
    """The claims header says how many agents are trained at 10M (from the shipped agents) and the clean score of
    those whose Table 2 games are computed: one count can run ahead of the other (an agent just exported)."""
    from barrel_lib.analysis import tables
    from barrel_lib.core.paths import DATA_DIR
    from barrel_lib.report.verdicts import agents_line

    t2 = pd.read_csv(DATA_DIR / "results" / "table2_reward.csv")
    clean = t2[(t2.status == "ours") & (t2.env == "default") & (t2.actions == "sampled") & (t2.steps == 10_000_000)]
    assert len(clean), "the committed Table 2 holds a 10M agent's clean games"
    first = clean.iloc[0]  # one 10M agent: the table keeps its rows and drops the other 10M agents'
    t2 = t2[(t2.steps != 10_000_000) | ((t2.game == first.game) & (t2.regime == first.regime))]
    t2.to_csv(tmp_path / "table2_reward.csv", index=False)
    share = f"{first['mean'] / first['paper_mean']:.0%}"
    agents = {(first.game, f"{first.regime}-t10000000")}
    monkeypatch.setattr(tables, "shipped", lambda game, cell: (game, cell) in agents)
    assert f"1 of the 12 is trained; its clean score is {share} of the paper's (" in agents_line(tmp_path)
    agents.add(("Breakout" if first.game != "Breakout" else "MsPacman", "nature-t10000000"))  # shipped, no clean games yet
    line = agents_line(tmp_path)
    assert f"2 of the 12 are trained; of the 1 with clean games computed, the clean score is {share} of the paper's; " \
           "1 has no clean games computed yet" in line
    t2[t2.steps != 10_000_000].to_csv(tmp_path / "table2_reward.csv", index=False)  # no 10M game computed
    assert "2 of the 12 are trained; their clean games are not computed yet (" in agents_line(tmp_path)
