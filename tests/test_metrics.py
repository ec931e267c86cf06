import math

import numpy as np
import pytest
import torch

from barrel_lib.method.metrics import Decisions, defense_metrics, polarization, reversed_any, reversed_top1, reversed_top2, successful


def decisions(clean, attacked, recovered, top2):
    return Decisions(np.array(clean), np.array(attacked), np.array(recovered), np.array(top2))


def test_constructed_case():
    d = decisions(
        clean=[0, 0, 1, 2, 3],
        attacked=[1, 0, 2, 0, 1],  # states 0, 2, 3, 4 attacked successfully; state 1 not
        recovered=[0, 0, 3, 0, 2],
        top2=[[0, 1], [0, 2], [1, 3], [2, 1], [3, 2]],
    )
    assert successful(d).tolist() == [True, False, True, True, True]
    assert reversed_top1(d).tolist() == [True, True, False, False, False]
    assert reversed_top2(d).tolist() == [True, True, True, False, True]
    assert reversed_any(d).tolist() == [True, True, True, False, True]
    r = defense_metrics(d)
    assert r["successful_attacks"] == 80.0
    assert r["reversed_top1_of_successful"] == 25.0 and r["reversed_top1"] == 40.0
    assert r["reversed_top2_of_successful"] == 75.0 and r["reversed_top2"] == 80.0
    assert r["reversed_any_of_successful"] == 75.0 and r["reversed_any"] == 80.0


def test_over_all_states_reversed_any_is_at_least_the_share_of_failed_attacks():
    rng = np.random.default_rng(0)
    clean, attacked = rng.integers(0, 4, 200), rng.integers(0, 4, 200)
    r = defense_metrics(decisions(clean, attacked, attacked, np.stack([clean, (clean + 1) % 4], 1)))
    assert r["reversed_any"] >= 100 - r["successful_attacks"] - 1e-9  # recovery that changes nothing
    assert r["reversed_top1"] == pytest.approx(100 - r["successful_attacks"])


def test_polarization_is_one_for_binary_maps_and_zero_for_flat_ones():
    assert polarization(torch.tensor([0.0, 1.0, 1.0, 0.0])) == 1.0
    assert polarization(np.full(10, 0.5)) == 0.0
    assert polarization(torch.tensor([0.25, 0.75])) == pytest.approx(0.5)


def test_no_successful_attack_gives_undefined_rates_not_a_crash():
    d = decisions([1, 2], [1, 2], [1, 0], [[1, 0], [2, 0]])
    r = defense_metrics(d)
    assert r["successful_attacks"] == 0.0
    assert math.isnan(r["reversed_top1_of_successful"]) and math.isnan(r["reversed_any_of_successful"])
    assert r["reversed_top1"] == 50.0


def test_empty_batch():
    e = np.array([], dtype=int)
    r = defense_metrics(Decisions(e, e, e, e.reshape(0, 2)))
    assert math.isnan(r["successful_attacks"]) and r["n_states"] == 0


def test_from_logits_and_concat():
    clean = torch.tensor([[0.1, 0.5, 0.3], [0.9, 0.0, 0.2]])
    attacked = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    recovered = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    d = Decisions.from_logits(clean, attacked, recovered)
    assert d.clean.tolist() == [1, 0] and d.attacked.tolist() == [0, 2] and d.recovered.tolist() == [2, 0]
    assert d.clean_top2.tolist() == [[1, 2], [0, 2]]
    both = Decisions.concat([d, d])
    assert both.clean.tolist() == [1, 0, 1, 0] and both.clean_top2.shape == (4, 2)
