"""The chapters beyond the paper: tables from the same cells as the replication pages, on the shipped agent."""

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from barrel_lib.analysis import beyond, tables
from barrel_lib.report import findings
from barrel_lib.training.checkpoints import REGIMES
from barrel_lib.analysis.results import Status, page_table
from barrel_lib.analysis.tables import Budget, check_parameters

@pytest.fixture(scope="session")  # session: made once per pytest-xdist worker (`--dist loadfile` keeps a file on one worker)
def tiny(tmp_path_factory):
    """A budget of one game, 16 of its states, PGD-2: every code path in seconds."""
    return Budget(episodes=1, max_states=16, pgd_steps=2, results_dir=tmp_path_factory.mktemp("beyond-results"))


def test_strength_grid_runs_every_step_count_once_and_restarts_at_the_middle_one():
    assert beyond.strength_grid([100, 10, 40], [1, 3]) == [(10, 1), (40, 1), (100, 1), (40, 3)]
    assert beyond.strength_grid([2], [1]) == [(2, 1)]


def test_sweep_marks_untrained_regimes_and_pgd_beats_noise(tiny, monkeypatch):
    # MsPacman BAM-CNN is shipped now: hide it, so the missing-agent row is tested whatever the queue has shipped
    real = tables.shipped
    hide = lambda game, regime: regime != "bam" and real(game, regime)
    monkeypatch.setattr(tables, "shipped", hide)
    monkeypatch.setattr(beyond, "shipped", hide)
    df = beyond.sweep_table("MsPacman", replace(tiny, pgd_steps=5), regimes=("bam_adv", "bam"), eps=(0.1,),
                            attacks=("linf_pgd", "noise"))
    assert (df[df.regime == "bam"].status == "not trained yet").all()
    ours = df[df.status == "ours"].set_index("attack")
    assert ours.loc["linf_pgd", "successful_attacks"] >= ours.loc["noise", "successful_attacks"]
    assert 0 < ours.loc["linf_pgd", "l2_of_box"] <= 1 + 1e-6  # an L-inf perturbation fills at most its box
    assert ours.n_states.eq(16).all() and ours.kept_recovered.between(0, 100).all()


def test_ablation_on_clean_states_counts_no_attack_and_bins_partition_the_states(tiny):
    df = beyond.ablation_table("MsPacman", tiny, regimes=("bam_adv",), eps=(0.1,))
    clean = df[df.eps.isna()]
    assert len(clean) == 4 and (clean.successful_attacks == 0).all()  # nothing attacked: no action changed
    attacked = df[df.eps == 0.1]
    assert attacked.successful_attacks.nunique() == 1  # one attack shared by the four readings
    bins = beyond.polarization_bins("MsPacman", tiny, eps=0.1)
    assert bins.n_states.sum() == 16
    assert (bins.polarization_from.diff().dropna() >= 0).all() and bins.polarization_to.max() <= 1


def test_adaptive_table_compares_both_attacks_on_the_same_states(tiny):
    df = beyond.adaptive_table("MsPacman", tiny, eps=(0.1,))
    assert list(df.attack) == [beyond.ADAPTIVE_LABELS[False], beyond.ADAPTIVE_LABELS[True]]
    assert df.n_states.eq(16).all() and df.recovered_fooled.between(0, 100).all()
    assert findings.adaptive_findings(df, pd.DataFrame({"status": []}))[0].startswith("- MsPacman, eps 0.1")


def test_inference_cost_times_every_model_at_every_batch():
    df = beyond.inference_cost(batches=(1, 4), repeats=2, readings=("mask",))
    assert len(df) == 6 and (df.ms_median > 0).all()
    assert set(df.model) == {"Nature-CNN", "BAM-CNN", "BAM-CNN + recovery (mask)"}


def _cost(bam: float, recovered: float, width: float = 0.05) -> pd.DataFrame:
    r = [1.0, bam, recovered, 1.0]
    return pd.DataFrame({"batch": [1, 1, 1, 64], "model": ["Nature-CNN", "BAM-CNN", "BAM-CNN + recovery (mask)", "Nature-CNN"],
                         "ratio_to_nature": r, "ratio_ci_low": [x - width for x in r], "ratio_ci_high": [x + width for x in r]})


def test_the_per_cpu_inference_table_replaces_this_cpus_rows_and_keeps_the_others():
    first = beyond.inference_by_cpu(_cost(1.4, 1.8), None, "AMD EPYC", False, 2, "2026-12-15")
    both = beyond.inference_by_cpu(_cost(1.0, 1.1), first, "Intel Xeon", True, 1, "2026-12-16")
    again = beyond.inference_by_cpu(_cost(1.05, 1.2), both, "Intel Xeon", True, 1, "2026-12-17")
    assert len(both) == 8 and len(again) == 8
    intel = again[again.cpu == "Intel Xeon"]
    assert set(intel.date) == {"2026-12-17"} and intel.ratio_to_nature.max() == 1.2
    amd = again[again.cpu == "AMD EPYC"]
    assert amd.ratio_to_nature.tolist() == first.ratio_to_nature.tolist() and set(amd.date) == {"2026-12-15"}
    with pytest.raises(ValueError, match="beyond_inference_by_cpu.csv"):
        beyond.inference_by_cpu(_cost(1.0, 1.1), pd.DataFrame({"batch": [1]}), "x", False, 1, "d")


def test_marginal_inference_is_judged_on_every_cpu_at_one_thread_on_its_interval():
    from barrel_lib.report.verdicts import Verdict, inference_claim
    fast = beyond.inference_by_cpu(_cost(1.05, 1.15), None, "Intel Xeon", True, 1, "d")
    slow = beyond.inference_by_cpu(_cost(1.4, 1.8), None, "AMD EPYC", False, 1, "d")
    assert inference_claim(fast).verdict == Verdict.REPRODUCED
    assert inference_claim(slow).verdict == Verdict.CONTRADICTED
    both = inference_claim(pd.concat([fast, slow]))
    assert both.verdict == Verdict.CONTRADICTED and "AMD EPYC: BAM-CNN 1.40 [1.35, 1.45]x, slowest recovery (mask) 1.80 [1.75, 1.85]x: contradicted" in both.evidence
    spanning = beyond.inference_by_cpu(_cost(1.1, 1.25, 0.1), None, "Intel Xeon", True, 1, "d")
    assert inference_claim(spanning).verdict == Verdict.INCONCLUSIVE
    # a CPU timed with two threads is named, not judged
    two = beyond.inference_by_cpu(_cost(1.4, 1.8), None, "AMD EPYC", False, 2, "d")
    mixed = inference_claim(pd.concat([fast, two]))
    assert mixed.verdict == Verdict.REPRODUCED and "another thread count or before the intervals, not judged: AMD EPYC" in mixed.evidence
    assert inference_claim(two).verdict == Verdict.NOT_COMPUTED and "1,993" not in mixed.evidence
    counts = pd.DataFrame([{"game": "MsPacman", "architecture": a, "features_extractor": n} for a, n in (("nature", 100), ("bam", 130))])
    assert "parameters added by BAM: 30" in inference_claim(fast, counts).evidence  # computed, not written in


def test_the_inference_ratios_carry_an_interval_over_repeats():
    df = beyond.inference_cost(batches=(1,), repeats=5, readings=("mask",))
    assert (df.ratio_ci_low <= df.ratio_to_nature + 1e-12).all() and (df.ratio_to_nature <= df.ratio_ci_high + 1e-12).all()
    assert df.set_index("model").loc["Nature-CNN", ["ratio_ci_low", "ratio_ci_high"]].tolist() == [1.0, 1.0]


def test_page_table_shows_counts_as_whole_numbers_and_lists_what_is_missing():
    df = pd.DataFrame([{"regime": "bam_adv", "steps": 40.0, "rate": 12.345, "status": "ours"},
                       {"regime": "bam", "steps": float("nan"), "status": "not trained yet", "command": "python -m x"}])
    text = page_table(df, ["regime", "steps", "rate"])
    assert "| bam_adv  |      40 |  12.35 |" in text or "|      40 |" in text
    assert "Not yet" in text and "python -m x" in text


@pytest.mark.parametrize("bad,match", [(dict(regimes=["nature_ad"]), "unknown regime"),
                                       (dict(attacks=["cw"]), "unknown attack"),
                                       (dict(readings=["prune"]), "unknown reading"),
                                       (dict(steps=[10, 0]), "steps"), (dict(restarts=[1.5]), "restarts")])
def test_bad_beyond_parameters_stop_with_what_is_valid(bad, match):
    with pytest.raises(ValueError, match=match):
        check_parameters(**bad)


def test_epsilons_print_as_readers_know_them():
    from barrel_lib.analysis.results import eps_label

    assert [eps_label(e) for e in (1 / 255, 3 / 255, 0.01, 0.05, float("nan"))] == ["1/255", "3/255", "0.01", "0.05", "clean"]


def test_reward_verdicts_say_which_cell_is_missing_when_only_one_is_computed():
    from barrel_lib.report.verdicts import reward_verdicts

    df = pd.DataFrame([{"game": "Breakout", "regime": "nature", "env": "default", "actions": "argmax", "mean": 5.3,
                        "ci_low": 4.6, "ci_high": 6.0, "status": "ours"},
                       {"game": "Breakout", "regime": "nature", "env": "attacked", "actions": "argmax",
                        "status": "not computed yet"}])
    lines = reward_verdicts(df, "argmax")
    assert lines and "attacked cell (argmax actions) is not computed yet" in lines[0]


def scores(mean, n=10, spread=10.0):
    """n game scores around ``mean`` (a fixed pattern, so an interval is what it is on every run)."""
    return list(mean + spread * (np.arange(n) - (n - 1) / 2) / (n / 2))


def table2_claim(cells, claim, game="MsPacman"):
    """The claim ``claim`` (its start) judged from Table 2 scores ``cells[(regime, env)]``."""
    from barrel_lib.report.verdicts import table2_claims

    found = [c for c in table2_claims({(game, r, e, "sampled"): v for (r, e), v in cells.items()}, [game]) if c.claim.startswith(claim)]
    assert len(found) == 1, [c.claim for c in found]
    return found[0]


def test_the_no_drop_claim_is_judged_on_the_difference_with_a_margin(tmp_path):
    from barrel_lib.report.verdicts import Verdict

    claim = lambda cells: table2_claim(cells, "Inference, MsPacman: the BAM layer does not drop")  # noqa: E731
    assert claim({("nature", "default"): scores(700)}).verdict == Verdict.NOT_TRAINED  # nothing to compare it with
    adv = {("nature_adv", "default"): scores(700), ("bam_adv", "default"): scores(699)}  # the second pair, no loss
    same = claim({("nature", "default"): scores(700), ("bam", "default"): scores(698), **adv})
    assert same.verdict == Verdict.REPRODUCED and "bam - nature -2.0" in same.evidence  # a clear absence of a loss
    worse = claim({("nature", "default"): scores(700), ("bam", "default"): scores(600), **adv})
    assert worse.verdict == Verdict.CONTRADICTED  # the loss's interval excludes 0
    wide = claim({("nature", "default"): scores(700, spread=400), ("bam", "default"): scores(650, spread=400), **adv})
    assert wide.verdict == Verdict.INCONCLUSIVE and "games would decide it" in wide.evidence


def test_a_claim_over_every_setting_waits_for_the_settings_not_judged_yet():
    """One pair of agents cannot reproduce "neither drops clean performance" (the other pair is not trained), but
    one pair with a clear loss contradicts it; one agent cannot reproduce "every agent scores worse", one agent
    clearly scoring more under attack contradicts it; one pair can reproduce "can improve" but not contradict it."""
    from barrel_lib.report.verdicts import Verdict

    no_drop = lambda cells: table2_claim(cells, "Inference, MsPacman: the BAM layer does not drop")  # noqa: E731
    assert no_drop({("nature", "default"): scores(700), ("bam", "default"): scores(698)}).verdict == Verdict.NOT_TRAINED
    assert no_drop({("nature", "default"): scores(700), ("bam", "default"): scores(600)}).verdict == Verdict.CONTRADICTED
    worse = lambda cells: table2_claim(cells, "Table 2 and Results, MsPacman: every agent scores noticeably worse")  # noqa: E731
    one = worse({("bam_adv", "default"): scores(1500), ("bam_adv", "attacked"): scores(600)})
    assert one.verdict == Verdict.NOT_TRAINED and "(1 of 4 agents)" in one.evidence and "bam_adv -900.0" in one.evidence
    assert worse({("bam_adv", "default"): scores(600), ("bam_adv", "attacked"): scores(700)}).verdict == Verdict.CONTRADICTED
    improve = lambda cells: table2_claim(cells, "Results, MsPacman: adversarial training can improve")  # noqa: E731
    assert improve({("nature", "default"): scores(700), ("nature_adv", "default"): scores(900)}).verdict == Verdict.REPRODUCED
    assert improve({("nature", "default"): scores(700), ("nature_adv", "default"): scores(500)}).verdict == Verdict.NOT_TRAINED


def test_the_attack_claim_needs_every_agent_clearly_worse_attacked():
    from barrel_lib.report.verdicts import Verdict

    claim = lambda cells: table2_claim(cells, "Table 2 and Results, MsPacman: every agent scores noticeably worse")  # noqa: E731
    clear = {(r, e): scores(700 if e == "default" else 100) for r in REGIMES for e in ("default", "attacked")}
    assert claim(clear).verdict == Verdict.REPRODUCED and "(4 of 4 agents)" in claim(clear).evidence
    spans = {**clear, ("bam", "default"): scores(700, spread=500), ("bam", "attacked"): scores(650, spread=500)}
    assert claim(spans).verdict == Verdict.INCONCLUSIVE  # "not clearly worse" is no longer a success
    zero = {**clear, ("nature", "default"): scores(0, spread=0), ("nature", "attacked"): scores(0, spread=0)}
    assert claim(zero).verdict == Verdict.CONTRADICTED  # 0 against 0 in every game: no drop at all


def test_clean_action_shares_name_what_each_reading_gives_up(tiny):
    from barrel_lib.report.verdicts import reading_dropped_actions

    df = beyond.clean_action_shares("MsPacman", tiny, regimes=("bam_adv",), readings=("mask", "literal"))
    ours = df[df.status == "ours"]
    assert set(ours.decision) == {"plain", "mask", "literal"}
    assert ((ours.groupby("decision").share.sum() - 100).abs() < 1e-9).all()
    lines = reading_dropped_actions(df)
    assert len(lines) == 2 and lines[0].startswith("- MsPacman BAM-CNN-Adv., clean states, `mask`: actions given up:")
    made = pd.DataFrame([{"game": "SpaceInvaders", "regime": "bam_adv", "decision": d, "action": a, "share": s, "status": "ours"}
                         for d, per in (("plain", (40, 60)), ("mask", (0, 100))) for a, s in zip(("LEFTFIRE", "RIGHT"), per)])
    assert reading_dropped_actions(made) == [
        "- SpaceInvaders BAM-CNN-Adv., clean states, `mask`: actions given up: LEFTFIRE (40.0% plain, 0.0% recovered)."]


def test_the_adversarial_improvement_claim_is_reproduced_by_either_pair():
    from barrel_lib.report.verdicts import Verdict

    claim = lambda cells: table2_claim(cells, "Results, MsPacman: adversarial training can improve")  # noqa: E731
    base = {("nature", "default"): scores(700), ("bam", "default"): scores(700)}
    assert claim(base).verdict == Verdict.NOT_TRAINED
    better = claim({**base, ("nature_adv", "default"): scores(900), ("bam_adv", "default"): scores(600)})
    assert better.verdict == Verdict.REPRODUCED and "(paper +66.0)" in better.evidence
    worse = claim({**base, ("nature_adv", "default"): scores(500), ("bam_adv", "default"): scores(600)})
    assert worse.verdict == Verdict.CONTRADICTED


def test_the_scaling_claim_orders_games_by_table1_ratio_and_reversed_top1():
    from barrel_lib.report.verdicts import scaling_claim

    def t1(rows):
        return pd.DataFrame([{"game": g, "actions": "sampled", "status": "ours", "ratio": r, "ratio_ci_low": r - 0.2,
                              "ratio_ci_high": r + 0.2} for g, r in rows])

    def t3(v):
        return pd.DataFrame([{"metric": "reversed_top1", "eps": 0.05, "status": "ours", "ours": v, "ci_low": v - 2, "ci_high": v + 2}])

    games = ("Breakout", "MsPacman", "SpaceInvaders")
    one = scaling_claim(t1([("MsPacman", 1.4)]), {"Breakout": None, "MsPacman": t3(20), "SpaceInvaders": None})
    assert one.verdict == "not computed yet"  # every game's BAM-CNN-Adv. is shipped: the tables are what is missing
    from barrel_lib.analysis import tables

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tables, "shipped", lambda game, regime: game == "MsPacman")
        assert scaling_claim(t1([("MsPacman", 1.4)]), {"Breakout": None, "MsPacman": t3(20), "SpaceInvaders": None}).verdict \
            == "not yet trained"
    alike = scaling_claim(t1([("Breakout", 4.0), ("MsPacman", 1.4), ("SpaceInvaders", 0.9)]),
                          {g: t3(v) for g, v in zip(games, (35, 22, 10))})
    assert alike.verdict == "reproduced" and alike.evidence.count("agrees") == 3 and "under 5%" not in alike.evidence
    opposite = scaling_claim(t1([("MsPacman", 1.4), ("SpaceInvaders", 3.0)]),
                             {"Breakout": None, "MsPacman": t3(22), "SpaceInvaders": t3(10)})
    assert opposite.verdict == "contradicted" and "contradicts" in opposite.evidence
    few = scaling_claim(t1([("MsPacman", 1.4), ("SpaceInvaders", 3.0)]),
                        {"Breakout": None, "MsPacman": t3(0.0), "SpaceInvaders": t3(0.3)})
    assert few.verdict == "inconclusive" and "under 5%" in few.evidence and "undecided" in few.evidence


def test_the_maps_claim_needs_adversarial_maps_that_recover_and_plain_maps_that_do_not():
    from barrel_lib.report.verdicts import maps_claims

    def rows(regime, top1_low):  # at eps 0.01 no recovery keeps 100 - 90 = 10%
        return [{"game": "MsPacman", "regime": regime, "reading": "mask", "status": "ours", "eps": e, "successful_attacks": s,
                 "reversed_top1_low": lo} for e, s, lo in ((float("nan"), 0.0, 80.0), (0.01, 90.0, top1_low), (0.1, 100.0, 0.0))]

    claim = lambda ab: next(c for c in maps_claims(pd.DataFrame(ab)) if "MsPacman" in c.claim)  # noqa: E731
    assert claim(rows("bam_adv", 15.0)).verdict == "not computed yet"  # both BAM agents are shipped: run the ablation
    from barrel_lib.analysis import tables

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tables, "shipped", lambda game, regime: regime == "bam_adv")
        assert claim(rows("bam_adv", 15.0)).verdict == "not yet trained"
    got = claim(rows("bam_adv", 15.0) + rows("bam", 8.0))
    assert got.verdict == "reproduced" and "BAM-CNN-Adv. 0.01; BAM-CNN none (of 2 epsilons)" in got.evidence
    assert claim(rows("bam_adv", 15.0) + rows("bam", 12.0)).verdict == "contradicted"
    assert claim(rows("bam_adv", 9.0) + rows("bam", 8.0)).verdict == "contradicted"
    literal = [{**r, "reading": "literal"} for r in rows("bam", 12.0)]
    got = claim(rows("bam_adv", 15.0) + rows("bam", 8.0) + literal)
    assert got.verdict == "contradicted" and "other readings recover BAM-CNN's decisions too: `literal` at 0.01" in got.evidence


def test_the_figure2_claim_reads_the_median_share_of_perturbation_kept(tmp_path):
    from barrel_lib.report.verdicts import claims

    def claim(kept, p10, p90):
        pd.DataFrame([{"game": "MsPacman", "eps": 0.1, "variant": "mask", "n_states": 64, "kept_median": kept,
                       "kept_p10": p10, "kept_p90": p90}]).to_csv(tmp_path / "figure2_perturbation_MsPacman.csv", index=False)
        return claims(tmp_path).set_index("claim").loc["Figure 2, MsPacman: recovery removes a significant part of the perturbation"]

    assert claim(1.26, 1.2, 1.3).verdict == "contradicted" and "kept 1.260 (10th-90th percentile 1.200-1.300)" in claim(1.26, 1.2, 1.3).evidence
    assert claim(0.5, 0.4, 0.6).verdict == "reproduced" and claim(0.5, 0.4, 0.6).page == "qualitative_MsPacman"
    assert claim(0.7, 0.5, 0.9).verdict == "inconclusive"


def test_ablation_scores_play_attacked_games_per_reading_in_table1s_cells(tmp_path):
    from barrel_lib.method.decide import Setting

    b = Budget(episodes=1, max_steps=50, attacked_max_steps=20, pgd_steps=2, results_dir=tmp_path)
    df = beyond.ablation_scores("MsPacman", b, "bam_adv", ("mask",), "sampled", eps=0.1)
    assert list(df.reading) == ["none (plain policy)", "mask"] and (df.status == "ours").all() and (df.eps == 0.1).all()
    folder = tmp_path / "cells" / "reward" / "MsPacman"
    attacked = {r: json.loads((folder / f"{r}-{Setting(0.1, None, 2).slug}-sampled.json").read_text())["mean"]
                for r in REGIMES if tables.shipped("MsPacman", r)}  # Table 2's attacked cells: the baselines
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [f"bam_adv-{Setting(0.1, 'mask', 2).slug}-sampled.json"] + [f"{r}-{Setting(0.1, None, 2).slug}-sampled.json" for r in attacked])
    rec, best = df.set_index("reading").loc["mask"], max(attacked, key=attacked.get)
    assert rec.best_baseline == best and rec.baseline_regimes == len(attacked) == 4
    if attacked[best] > 0:  # Table 1's ratio under this reading, inside its interval
        assert rec.over_baseline == pytest.approx(rec["mean"] / attacked[best])
        assert rec.over_baseline_low <= rec.over_baseline + 1e-9 and rec.over_baseline <= rec.over_baseline_high + 1e-9
    else:
        assert pd.isna(rec.over_baseline)
    assert pd.isna(df.set_index("reading").loc["none (plain policy)"].get("over_baseline"))
    cell = lambda reading: json.loads((folder / f"bam_adv-{Setting(0.1, reading, 2).slug}-sampled.json").read_text())  # noqa: E731
    same = (cell("mask")["scores"], cell("mask")["lengths"]) == (cell(None)["scores"], cell(None)["lengths"])
    assert rec.same_games_as_plain == ("yes" if same else "no")
    clean = beyond.ablation_scores("MsPacman", b, "bam_adv", ("mask",), "sampled")
    assert clean.eps.isna().all() and "over_baseline" not in clean and len(list(folder.iterdir())) == len(attacked) + 3


def test_the_findings_give_table1s_ratio_under_every_reading(tmp_path):
    from barrel_lib.report.findings import beyond_findings

    row = lambda reading, r, lo, hi: {"game": "MsPacman", "eps": 0.05, "reading": reading, "status": "ours", "best_baseline": "bam_adv",
                                      "baseline_mean": 456.0, "over_baseline": r, "over_baseline_low": lo, "over_baseline_high": hi}
    pd.DataFrame([{"game": "MsPacman", "eps": 0.05, "reading": "none (plain policy)", "status": "ours"},
                  row("mask", 1.48, 1.15, 1.87), row("literal", 0.9, 0.7, 1.1)]).to_csv(tmp_path / "beyond_ablation_attacked_scores.csv", index=False)
    f = beyond_findings(tmp_path)
    (finding,) = f[f.question.str.startswith("Table 1 under every reading, MsPacman, eps 0.05, sampled actions")].finding
    assert finding == "mask: x1.48 [1.15, 1.87], literal: x0.90 [0.70, 1.10] (clearly above 1 under 1 of 2 readings)"


def _form_row(form, eps, r, lo, hi, s=50.0):
    return {"game": "MsPacman", "regime": {"sum": "bam_adv", "product": "bam_adv-bamproduct"}[form], "form": form,
            "eps": eps, "status": "ours", "polarization": 0.3 if form == "sum" else 0.6, "reversed_top1": r,
            "reversed_top1_low": lo, "reversed_top1_high": hi, "successful_attacks": s,
            "successful_attacks_low": s - 5, "successful_attacks_high": s + 5}


def test_the_bam_form_findings_say_higher_lower_only_where_intervals_part(tmp_path):
    from barrel_lib.report.findings import bam_form_findings, beyond_findings
    from barrel_lib.report.verdicts import compare_intervals

    assert compare_intervals((10, 20), (21, 30)) == "higher" and compare_intervals((10, 20), (1, 9.9)) == "lower"
    assert compare_intervals((10, 20), (20, 30)) == "not distinguishable"
    df = pd.DataFrame([_form_row("sum", np.nan, 80, 75, 85, 0), _form_row("product", np.nan, 70, 60, 78, 0),
                       _form_row("sum", 0.01, 20, 17, 24), _form_row("product", 0.01, 40, 30, 50, 70),
                       _form_row("sum", 0.1, 20, 17, 24), _form_row("product", 0.1, 22, 18, 26)])
    ev = {"sum": {"mean": 780.0, "std": 177.1, "n_episodes": 10, "actions": "sampled"},
          "product": {"mean": 900.0, "std": 100.0, "n_episodes": 10, "actions": "sampled"}}
    lines = bam_form_findings(df, ev)
    assert lines[0] == "- Export evaluation (sum 780.0 +- 177.1, product 900.0 +- 100.0; 10 games, sampled actions)."
    assert lines[1] == ("- Clean states: polarization (mean |2M - 1|) sum 0.300, product 0.600; recovery keeps the plain policy's "
                        "action on sum 80.0% [75.0, 85.0], product 70.0% [60.0, 78.0] (product not distinguishable).")
    assert "Reversed-TOP-1 sum 20.0% [17.0, 24.0], product 40.0% [30.0, 50.0] (product higher)" in lines[2]
    assert "successful attacks sum 50.0% [45.0, 55.0], product 70.0% [65.0, 75.0] (product higher)" in lines[2]
    assert "(product not distinguishable)" in lines[3]
    assert bam_form_findings(df[df.form == "sum"], ev) == []  # one form shipped: no comparison
    df.to_csv(tmp_path / "beyond_bam_form_MsPacman.csv", index=False)
    (finding,) = beyond_findings(tmp_path).finding
    assert finding == "Reversed-TOP-1 of the product form eps 0.01: 40.0% against 20.0% (higher); eps 0.1: 22.0% against 20.0% (not distinguishable)"


def test_the_inference_page_reuses_this_cpus_times_at_its_protocol_and_times_anew_otherwise():
    df = beyond.inference_cost(batches=(1, 4), repeats=3, readings=("mask",))
    table = beyond.inference_by_cpu(df, None, "Intel Xeon", False, 1, "d")
    again = beyond.measured_here(table, "Intel Xeon", 1, (1, 4), ("mask",))
    assert again is not None and again.equals(df[again.columns]) and list(again.columns) == list(df.columns)
    assert beyond.measured_here(table, "Intel Xeon", 2, (1, 4), ("mask",)) is None  # another thread count
    assert beyond.measured_here(table, "AMD EPYC", 1, (1, 4), ("mask",)) is None  # another CPU
    assert beyond.measured_here(table, "Intel Xeon", 1, (1, 64), ("mask",)) is None  # another batch
    assert beyond.measured_here(table, "Intel Xeon", 1, (1, 4), ("mask", "literal")) is None  # another reading


def test_a_build_on_a_cpu_never_timed_shows_the_latest_times_kept_and_times_nothing():
    """A fresh clone's build on another CPU leaves the committed times as they are (issue 37: git status clean);
    only a table with nothing at the protocol makes the page time this CPU."""
    df = beyond.inference_cost(batches=(1, 4), repeats=3, readings=("mask",))
    table = beyond.inference_by_cpu(df, None, "Intel Xeon", False, 1, "2026-01-01")
    table = beyond.inference_by_cpu(df, table, "AMD EPYC", False, 1, "2026-02-01")
    shown, cpu = beyond.kept_times(table, "Some New CPU", 1, (1, 4), ("mask",))
    assert cpu == "AMD EPYC" and shown.equals(beyond.measured_here(table, "AMD EPYC", 1, (1, 4), ("mask",)))
    assert beyond.kept_times(table, "Intel Xeon", 1, (1, 4), ("mask",))[1] == "Intel Xeon"  # this CPU's own, when kept
    assert beyond.kept_times(table, "Some New CPU", 2, (1, 4), ("mask",)) == (None, None)  # none at this protocol: time it
    assert beyond.kept_times(None, "Some New CPU", 1, (1, 4), ("mask",)) == (None, None)


# ---------------------------------------------------------------- the attack suite and transfer attacks (issue 40)
def _cell(clean, attacked, recovered):
    return {"clean": clean, "attacked": attacked, "recovered": recovered, "clean_top2": [[a, a] for a in clean],
            "game": [0, 0, 1, 1]}


def test_the_worst_of_the_suite_fools_a_state_any_attack_fooled_and_keeps_only_what_all_kept():
    cells = {"PGD-10": _cell([0, 1, 2, 3], [0, 2, 2, 3], [0, 1, 2, 0]),
             "MAD-40": _cell([0, 1, 2, 3], [1, 1, 2, 3], [0, 1, 2, 3])}
    d = beyond.worst_of(cells, "synthetic")
    assert (d.attacked != d.clean).tolist() == [True, True, False, False]
    assert (d.recovered == d.clean).tolist() == [True, True, True, False]
    with pytest.raises(ValueError, match="different states"):
        beyond.worst_of({**cells, "FGSM": _cell([0, 1, 2, 2], [0, 1, 2, 2], [0, 1, 2, 2])}, "synthetic")


@pytest.mark.parametrize("name,parsed", [("PGD-10", ("linf_pgd", 10)), ("MAD-40", ("mad", 40)), ("FGSM", ("fgsm", 1))])
def test_suite_names_parse_and_bad_ones_say_how_to_write_them(name, parsed):
    assert beyond.suite_attack(name) == parsed
    for bad in ("PGD", "FGSM-3", "CW-10", "PGD-0", "PGD-x"):
        with pytest.raises(ValueError, match="PGD-<steps>"):
            beyond.suite_attack(bad)


def test_the_suite_reuses_the_sweeps_cells_for_pgd40_and_fgsm():
    for name, e in (("PGD-40", 0.05), ("FGSM", 0.01)):
        kind = "linf_pgd" if name == "PGD-40" else "fgsm"
        assert beyond.suite_setting(name, e, "bam_adv") == tables.Setting(e, "mask", 40, attack=kind)
    assert beyond.suite_setting("PGD-10", 0.1, "nature").slug == "pgd0.1-s10"


def test_suite_table_reports_every_attack_and_a_worst_case_at_least_as_strong(tiny):
    df = beyond.suite_table("MsPacman", tiny, regimes=("bam_adv",), eps=(0.1,), suite=("PGD-2", "MAD-2", "FGSM"))
    ours = df[df.status == "ours"].set_index("attack")
    assert list(ours.index) == ["PGD-2", "MAD-2", "FGSM", beyond.WORST]
    assert ours.loc[beyond.WORST, "successful_attacks"] >= ours.successful_attacks.drop(beyond.WORST).max()
    assert ours.loc[beyond.WORST, "kept_recovered"] <= ours.kept_recovered.drop(beyond.WORST).min()
    wide = beyond.suite_wide(df)
    assert len(wide) == 1 and wide.game.iloc[0] == "MsPacman" and {"PGD-2", "MAD-2", "FGSM", beyond.WORST, "kept"} <= set(wide.columns)
    worst = ours.loc[beyond.WORST]
    assert wide.gain.iloc[0] == pytest.approx(worst.kept_recovered - (100 - worst.successful_attacks))


def test_transfer_table_crafts_on_the_named_source_and_keys_its_cells_by_it(tiny):
    df = beyond.transfer_table("MsPacman", tiny, sources=("nature_adv",), eps=(0.1,))
    ours = df[df.status == "ours"].set_index("source")
    assert list(ours.index) == ["white-box (the target itself)", "nature_adv"]
    assert ours.n_states.eq(16).all() and ours.kept_recovered.between(0, 100).all()
    # recovery's gain is paired: kept with recovery minus kept without (100 - changed), inside its own interval
    assert np.allclose(ours.recovery_gain, ours.kept_recovered - (100 - ours.successful_attacks))
    assert (ours.gain_low <= ours.recovery_gain + 1e-9).all() and (ours.recovery_gain <= ours.gain_high + 1e-9).all()
    path = tables.state_cell_path("MsPacman", "bam_adv", tables.Setting(0.1, "mask", 2, source="nature_adv"), tiny)
    from barrel_lib.analysis.results import read_cell

    cell = read_cell(path)
    assert path.name == "bam_adv-pgd0.1-mask-s2-fromnature_adv-n16.json"
    assert cell["key"]["source_sha256"] == tables.sha("MsPacman", "nature_adv")


@pytest.fixture(scope="session")
def tiny_games(tmp_path_factory):
    """One game, cut at 20 attacked steps, PGD-2: the game tables' code paths in seconds."""
    return Budget(episodes=1, max_steps=30, attacked_max_steps=20, pgd_steps=2, results_dir=tmp_path_factory.mktemp("play"))


def test_small_budget_scores_put_each_recovered_row_over_the_plain_agent_and_the_better_baseline(tiny_games):
    df = beyond.small_budget_scores("MsPacman", tiny_games, eps=(0.01,), readings=("mask",))
    ours = df[df.status == "ours"]
    quiet = ours[ours.eps.isna() & (ours.regime != "random")]  # first, no attack: recovery's cost with nothing to recover
    assert list(zip(quiet.regime, quiet.reading, quiet.actions)) == [("bam_adv", "none (plain policy)", "sampled"),
                                                                     ("bam_adv", "mask", "sampled")]
    assert list(quiet.index) == [0, 1]
    table2 = tables.reward_cell("MsPacman", "bam_adv", tables.Setting(), "sampled", tiny_games)["scores"]
    assert quiet.iloc[0]["mean"] == pytest.approx(np.mean(table2))  # the plain row is Table 2's clean cell
    if quiet.iloc[0]["mean"] > 0:
        assert quiet.iloc[1].over_plain == pytest.approx(quiet.iloc[1]["mean"] / quiet.iloc[0]["mean"])
    assert quiet.over_clean.isna().all()
    sampled = ours[(ours.actions == "sampled") & ours.eps.notna()]
    assert list(zip(sampled.regime, sampled.reading)) == [("bam_adv", "none (plain policy)"), ("bam_adv", "mask"),
                                                          ("nature_adv", "none (plain policy)")]
    rec = sampled[sampled.reading == "mask"].iloc[0]
    plain = sampled.iloc[0]
    if plain["mean"] > 0:
        assert rec.over_plain == pytest.approx(rec["mean"] / plain["mean"])
    assert rec.best_baseline in ("bam_adv", "nature_adv")
    assert set(ours[ours.actions == "argmax"].reading) == {"none (plain policy)", "mask"}  # the control at eps 0.01
    clean = tables.reward_cell("MsPacman", "bam_adv", tables.Setting(), "sampled", tiny_games)["scores"]
    if np.mean(clean) > 0:  # the plain rows over the same agent's clean games: what the attack takes
        assert plain.over_clean == pytest.approx(plain["mean"] / np.mean(clean))
    if quiet.iloc[1]["mean"] > 0:  # a recovered row over the same reading's unattacked games
        assert rec.over_clean == pytest.approx(rec["mean"] / quiet.iloc[1]["mean"])
    control = ours[(ours.actions == "argmax") & (ours.reading == "mask")].iloc[0]
    assert "over_clean" not in control or control.over_clean != control.over_clean  # no unattacked argmax row
    assert df.iloc[-1].regime == "random" and "_scores" not in df
    rand = tables.random_cell("MsPacman", tiny_games)["scores"]
    if np.mean(rand) > 0:  # every attacked row over random play in the same games; the unattacked rows are not
        assert rec.over_random == pytest.approx(rec["mean"] / np.mean(rand))
    assert quiet.over_random.isna().all()


def test_small_budget_scores_play_any_shipped_bam_agent_alone(tiny_games):
    snap = "bam_adv-t10000000-at4000000"  # the budget chapter's 4M snapshot: no baseline, no random row
    df = beyond.small_budget_scores("MsPacman", tiny_games, eps=(0.01,), readings=("mask",), control_eps=None,
                                    agent=snap, baseline=None, random=False)
    assert list(zip(df.regime, df.reading)) == [(snap, "none (plain policy)"), (snap, "mask")] * 2
    assert df.eps.isna().tolist() == [True, True, False, False]
    rec = df.iloc[3]
    if df.iloc[2]["mean"] > 0:
        assert rec.over_plain == pytest.approx(rec["mean"] / df.iloc[2]["mean"])
    assert len(beyond.small_budget_scores("MsPacman", tiny_games, eps=(0.01,), readings=("mask",), control_eps=None,
                                          agent=snap, baseline=None, random=False, clean=False)) == 2
    assert "over_best" not in df or rec.over_best != rec.over_best  # no other agent: no Table 1 ratio
    key = tables.reward_cell("MsPacman", snap, tables.Setting(0.01, "mask", 2), "sampled", tiny_games)["key"]
    assert key["regime"] == snap and key["sha256"] == tables.sha("MsPacman", snap)


def test_the_best_reading_is_the_ablations_and_mask_without_one():
    ab = pd.DataFrame({"game": ["Breakout"] * 2, "regime": ["bam_adv"] * 2, "eps": [0.01, 0.01],
                       "reading": ["mask", "literal-skip"], "reversed_top1": [0.0, 28.6], "status": ["ours", "ours"]})
    assert beyond.best_reading(ab, "Breakout") == "literal-skip"
    assert beyond.best_reading(ab, "MsPacman") == "mask" and beyond.best_reading(None, "Breakout") == "mask"
    assert beyond.play_readings(["mask", "best"], "Breakout", ab) == ("mask", "literal-skip")
    assert beyond.play_readings(["mask", "best"], "MsPacman", ab) == ("mask",)
    with pytest.raises(ValueError, match="unknown reading 'soft'"):
        beyond.play_readings(["soft"], "Breakout", ab)


def test_transfer_scores_play_each_source_and_compare_recovery_under_the_same_attack(tiny_games):
    df = beyond.transfer_scores("MsPacman", tiny_games, eps=0.05, sources=("nature",))
    ours = df[df.status == "ours"]
    attacked = ours[ours.regime != "random"]
    assert list(attacked.source.unique()) == ["white-box (the target itself)", "nature"]
    assert ours[ours.reading == "mask"].over_plain.notna().all() or (ours[ours.reading != "mask"]["mean"] == 0).any()
    assert df.iloc[-1].regime == "random" and "_scores" not in df  # random play in the same games, last
    rand = tables.random_cell("MsPacman", tiny_games)["scores"]
    if np.mean(rand) > 0:  # every attacked row over random play's mean
        assert attacked.over_random.to_numpy() == pytest.approx(attacked["mean"].to_numpy() / np.mean(rand))


def test_robust_rl_scores_give_the_attacked_share_of_the_clean_score(tiny_games):
    df = beyond.robust_rl_scores("MsPacman", tiny_games, regimes=("nature",), eps=(1 / 255,), steps=2)
    assert len(df) == 2 and df.status.eq("ours").all() and np.isnan(df.eps.iloc[0])
    cell = tables.reward_cell("MsPacman", "nature", tables.Setting(1 / 255, pgd_steps=2), "sampled",
                              replace(tiny_games, cached_only=True))
    assert cell is not None and cell["scores"] == [df.iloc[1]["mean"]]


def test_play_command_line_computes_the_pages_cells_for_the_named_agent(monkeypatch):
    calls = []
    monkeypatch.setattr(beyond, "small_budget_scores", lambda *a, **k: calls.append((a, k)) or pd.DataFrame())
    monkeypatch.setattr(beyond.Tables, "get", lambda self, name: None)  # no ablation table: "best" reads as mask
    beyond.play_main(["MsPacman", "--agent", "bam_adv", "--eps", "1/255", "0.01", "--readings", "mask", "best",
                      "--episodes", "40", "--baseline", "nature_adv", "--control", "--random"])
    (args, kw), = calls
    game, budget, eps, readings, actions, control = args
    assert (game, eps, readings, actions, control) == ("MsPacman", [1 / 255, 0.01], ("mask",), "sampled", beyond.CONTROL_EPS)
    assert budget == Budget(episodes=40)  # the notebooks' other defaults: the same cache keys as the page
    assert kw == {"agent": "bam_adv", "baseline": "nature_adv", "random": True, "clean": True}
    calls.clear()
    beyond.play_main(["SpaceInvaders", "--eps"])
    assert calls[-1][0][2] == [] and calls[-1][1]["clean"]  # no epsilon: the unattacked games alone
    calls.clear()
    beyond.play_main(["Breakout", "--readings", "--no-clean"])
    assert calls[0][0][3] == () and calls[0][0][5] is None
    assert calls[0][1] == {"agent": "bam_adv", "baseline": None, "random": False, "clean": False}


def test_play_command_line_with_cached_only_names_itself_as_the_command_that_computes_the_missing_rows(monkeypatch):
    """``make book`` renders a pending page from the cells and computes none, so a missing row's command is the
    line the user ran, without --cached-only."""
    from barrel_lib.analysis.tables import NOT_COMPUTED

    rows = pd.DataFrame([{"reading": "mask", "status": Status.OURS, "command": np.nan},
                         {"reading": "literal-skip", **NOT_COMPUTED}])
    monkeypatch.setattr(beyond, "small_budget_scores", lambda *a, **k: rows)
    monkeypatch.setattr(beyond.Tables, "get", lambda self, name: None)
    df = beyond.play_main(["SpaceInvaders", "--readings", "mask", "best", "--cached-only", "--random"])
    assert df.command.iloc[1] == "python -m barrel_lib.analysis.beyond SpaceInvaders --readings mask best --random"
    assert df.command.isna().iloc[0]  # a computed row has no command
    assert beyond.play_main(["SpaceInvaders"]).command.iloc[1] == NOT_COMPUTED["command"]  # computing: left as it is


@pytest.mark.parametrize("argv, says", [
    (["MsPacman", "--agent", "nature_adv"], "recovery needs a BAM agent"),
    (["MsPacman", "--agent", "bam_adv-seed9"], "train it with `python -m barrel_lib.train --game MsPacman --arch bam --adv --seed 9`"),
    (["MsPacman", "--baseline", "nature-foo"], "unknown regime 'nature-foo'"),
    (["MsPacman", "--eps", "3"], "outside (0, 1]"),
    (["MsPacman", "--eps", "1/x"], "write a number (0.01) or a fraction (1/255)"),
    (["MsPacman", "--episodes", "0"], "--episodes must be at least 1"),
])
def test_play_command_line_refuses_bad_input_before_any_game(argv, says, monkeypatch, capsys):
    monkeypatch.setattr(beyond, "small_budget_scores", lambda *a, **k: pytest.fail("played despite bad input"))
    with pytest.raises(SystemExit):
        beyond.play_main(argv)
    assert says in capsys.readouterr().err
