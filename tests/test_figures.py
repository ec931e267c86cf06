"""The figure pages read their numbers from cached cells (issue 37: a render on another CPU shows the numbers
computed before), and the attention claim is judged on a contrast with an interval over games (issue 36)."""

import numpy as np
import pandas as pd
import pytest
import torch


def test_contrast_tells_a_map_near_zero_everywhere_from_a_polarized_one():
    from barrel_lib.figures import contrast_per_state
    from barrel_lib.metrics import polarization_per_state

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
    from barrel_lib.figures import (attention_cell, attention_row, figure2_arrays, figure2_cell, kept_cell, kept_frame,
                                    perturbation_kept, qualitative)
    from barrel_lib.tables import defense_states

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
    from barrel_lib.verdicts import attention_claims, attention_lines

    (c,) = attention_claims("MsPacman", _attention(contrast, low, high))
    assert c.verdict.value == want and c.counted and "mean |2M - 1| 0.9 [0.8" in c.evidence.replace("0.900", "0.9")
    assert f": {want}.**" in attention_lines(_attention(contrast, low, high))[0]


def test_table2_and_table3_figures_draw_ours_the_papers_and_the_no_recovery_bar():
    from barrel_lib.figures import table2_figure, table3_figure
    from barrel_lib.paths import DATA_DIR
    from barrel_lib.tables import table2_wide

    t3 = pd.read_csv(DATA_DIR / "results" / "table3_defense_MsPacman.csv")
    fig = table3_figure(t3, "MsPacman")
    top1 = fig.axes[1]
    assert top1.get_title() == "Reversed-TOP-1" and "no recovery" in [l.get_label() for l in top1.get_lines()]
    ok = t3[(t3.metric == "successful_attacks")].sort_values("eps")
    no_recovery = next(l for l in top1.get_lines() if l.get_label() == "no recovery")
    assert np.allclose(no_recovery.get_ydata(), 100 - ok.ours.to_numpy())
    wide = table2_wide(pd.read_csv(DATA_DIR / "results" / "table2_reward.csv"))
    assert len(table2_figure(wide).axes) == wide.game.nunique() and len(wide) == 12
