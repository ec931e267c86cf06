"""The figure pages read their numbers from cached cells (issue 37: a render on another CPU shows the numbers
computed before), and the attention claim is judged on a contrast with an interval over games (issue 36)."""

import numpy as np
import pandas as pd
import pytest
import torch


def test_contrast_tells_a_map_near_zero_everywhere_from_a_polarized_one():
    from barrel_lib.report.figures import contrast_per_state
    from barrel_lib.method.metrics import polarization_per_state

    binary = torch.zeros(1, 4, 10, 10)
    binary[:, :, :5] = 1.0
    flat_low = torch.full((1, 4, 10, 10), 0.01)
    flat_low[:, :, 0, 0] = 0.05
    half = torch.full((1, 4, 10, 10), 0.5)
    assert contrast_per_state(binary)[0] == pytest.approx(1.0)
    assert contrast_per_state(half)[0] == pytest.approx(0.0)
    # mean |2M - 1| calls the map near 0 everywhere polarized; its contrast does not
    assert polarization_per_state(flat_low)[0] > 0.95 and contrast_per_state(flat_low)[0] < 0.05
    # channel attention alone: half the channels at 1, half at 0, the same everywhere on the screen
    channels = torch.zeros(1, 4, 10, 10)
    channels[:, :2] = 1.0
    assert contrast_per_state(channels)[0] == pytest.approx(0.0) and contrast_per_state(channels, areas=False)[0] == pytest.approx(1.0)


def _never():
    pytest.fail("a cached cell was computed again")


def test_the_attention_and_figure2_cells_are_computed_once_and_read_back(tmp_path):
    from barrel_lib.report.figures import (attention_cell, attention_row, figure2_arrays, figure2_cell, kept_cell,
                                           kept_frame, perturbation_kept, qualitative)
    from barrel_lib.analysis.tables import defense_states

    states = defense_states("MsPacman", episodes=1, max_states=4)
    got = attention_cell("MsPacman", "bam_adv", 0.1, 1, 4, lambda: states, tmp_path)
    again = attention_cell("MsPacman", "bam_adv", 0.1, 1, 4, _never, tmp_path)
    assert again["digest"] == got["digest"] and sum(got["hist"]) == got["n_values"] and len(got["contrast_per_state"]) == 4
    row = attention_row(again)
    assert row["contrast_ci_low"] <= row["contrast"] <= row["contrast_ci_high"] and row["games_n"] == 1
    assert np.mean(got["polarization_per_state"]) == pytest.approx(got["polarization"])

    q = figure2_arrays(figure2_cell("MsPacman", 0.1, "mask", 4, tmp_path, lambda: states))
    back = figure2_arrays(figure2_cell("MsPacman", 0.1, "mask", 4, tmp_path, _never))
    fresh = qualitative("MsPacman", states[0], 0.1, "mask")
    for k in ("obs", "obs_adv", "F", "F_adv", "M_adv", "F_rec"):
        assert np.array_equal(back[k], q[k]) and np.array_equal(back[k], fresh[k])
    assert back["actions"] == fresh["actions"]

    kept = kept_frame(kept_cell("MsPacman", 0.1, "mask", 4, tmp_path, lambda: states))
    assert kept.equals(kept_frame(kept_cell("MsPacman", 0.1, "mask", 4, tmp_path, _never)))
    assert np.allclose(kept.kept, perturbation_kept("MsPacman", states[0], 0.1, "mask").kept)


def _attention(contrast, low, high):
    return pd.DataFrame([{"game": "MsPacman", "regime": "bam_adv", "steps": 1, "states": "clean", "polarization": 0.9,
                          "polarization_ci_low": 0.85, "polarization_ci_high": 0.95, "share_below_0.1": 0.9,
                          "share_above_0.9": 0.0, "median": 0.01, "contrast": contrast, "contrast_ci_low": low,
                          "contrast_ci_high": high, "contrast_volume": 0.6, "states_n": 512, "games_n": 10}])


@pytest.mark.parametrize("contrast, low, high, want", [(0.7, 0.6, 0.8, "reproduced"), (0.5, 0.3, 0.7, "inconclusive"),
                                                       (0.1, 0.05, 0.2, "contradicted")])
def test_the_attention_claim_reads_the_contrasts_interval_against_its_bar(contrast, low, high, want):
    from barrel_lib.report.verdicts import attention_claims, attention_lines

    (c,) = attention_claims("MsPacman", _attention(contrast, low, high))
    assert c.verdict.value == want and c.counted and "mean |2M - 1| 0.9 [0.8" in c.evidence.replace("0.900", "0.9")
    assert f": {want}.**" in attention_lines(_attention(contrast, low, high))[0]


def test_table2_and_table3_figures_draw_ours_the_papers_and_the_no_recovery_bar():
    from barrel_lib.report.figures import table2_figure, table3_figure
    from barrel_lib.core.paths import DATA_DIR
    from barrel_lib.analysis.tables import table2_wide

    from barrel_lib.analysis.results import Tables

    t3 = Tables(DATA_DIR / "results").get("table3", "MsPacman")  # the 2M agent's rows (the table holds each training's)
    fig = table3_figure(t3, "MsPacman")
    top1 = fig.axes[1]
    assert top1.get_title() == "Reversed-TOP-1" and "no recovery" in [l.get_label() for l in top1.get_lines()]
    ok = t3[(t3.metric == "successful_attacks")].sort_values("eps")
    no_recovery = next(l for l in top1.get_lines() if l.get_label() == "no recovery")
    assert np.allclose(no_recovery.get_ydata(), 100 - ok.ours.to_numpy())
    wide = table2_wide(Tables(DATA_DIR / "results").get("table2"))
    assert len(table2_figure(wide).axes) == wide.game.nunique() and len(wide) == 12


def test_table1_figure_draws_each_ratio_with_its_interval_and_names_a_row_without_one():
    from barrel_lib.report.figures import table1_figure

    df = pd.DataFrame([
        {"game": "MsPacman", "actions": "sampled", "ratio": 1.4, "ratio_ci_low": 0.9, "ratio_ci_high": 2.0, "paper_ratio": 1.36, "status": "ours"},
        {"game": "Breakout", "actions": "sampled", "ratio": float("nan"), "ratio_ci_low": float("nan"), "ratio_ci_high": float("nan"),
         "paper_ratio": 4.2, "status": "ours"},
        {"game": "SpaceInvaders", "actions": "sampled", "status": "not computed yet"}])
    ax = table1_figure(df).axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == ["MsPacman (sampled)", "Breakout (sampled): no ratio, baseline 0"]  # the row not computed is left out
    paper = next(l for l in ax.get_lines() if l.get_label() == "paper")
    assert list(paper.get_xdata()) == [1.36, 4.2]
    ours = [c for c in ax.containers if c.get_label() == "ours [95%]"][0]
    assert list(ours.lines[0].get_xdata()) == [1.4]


def test_the_sweep_for_reading_has_one_row_per_attack_and_epsilon_and_a_column_per_agent():
    from barrel_lib.analysis.beyond import sweep_figure, sweep_wide

    rows = [{"game": "MsPacman", "regime": r, "attack": a, "eps": e, "status": "ours", "successful_attacks": s,
             "success_low": s - 5, "success_high": s + 5, "kept_recovered": k if r == "bam_adv" else float("nan"),
             "kept_low": 1.0, "kept_high": 9.0}
            for a in ("linf_pgd", "noise") for e in (0.01, 0.05) for r, s, k in (("nature", 80.0, 0), ("bam_adv", 60.0, 30.0))]
    wide = sweep_wide(pd.DataFrame(rows))
    assert len(wide) == 4 and list(wide.attack.unique()) == ["L-inf PGD (the paper's attack)", "uniform noise in [-eps, eps]"]
    assert (wide.nature == 80).all() and (wide.bam_adv_low == 55).all() and (wide.kept == 30).all()
    fig = sweep_figure(pd.DataFrame(rows))
    crosses = [l for ax in fig.axes for l in ax.get_lines() if l.get_label() == "paper, BAM-CNN-Adv. (Table 3)"]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [0.01, 0.05, 0.1, 0.5]  # on the L-inf PGD panel only


def test_a_reader_table_names_agents_and_epsilons_as_the_paper_does_and_lists_what_is_missing():
    from barrel_lib.analysis.results import reader_table

    df = pd.DataFrame([{"regime": "bam_adv", "eps": 1 / 255, "n_states": 500.0, "x": 20.44, "lo": 17.5, "hi": 24.6, "status": "ours"},
                       {"regime": "nature", "eps": float("nan"), "n_states": 500.0, "x": float("nan"), "lo": 1.0, "hi": 2.0, "status": "ours"},
                       {"regime": "bam", "eps": 0.05, "status": "not computed yet", "command": "make book"}])
    text = reader_table(df, {"agent": "regime", "eps": "eps", "states": "n_states", "rate (%) [95%]": ("x", "lo", "hi")}, "t.csv", d=1)
    lines = text.splitlines()
    assert "| BAM-CNN-Adv. | 1/255 | 500 | 20.4 [17.5, 24.6] |" in [" ".join(l.split()) for l in lines]
    assert "| Nature-CNN | clean | 500 | – |" in [" ".join(l.split()) for l in lines]
    assert "Every column of the table: `data/results/t.csv`." in text
    assert text.index("Not yet:") > text.index("t.csv") and "make book" in text.split("Not yet:")[1]
