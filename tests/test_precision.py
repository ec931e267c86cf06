"""Precision per machine: the choice, the bf16 CNN against float32, and float32 wherever a checkpoint is loaded."""

import json

import pytest
import torch

import barrel_lib.core.precision as precision
import gymnasium as gym

from barrel_lib.method.models import NatureCNN, build_policy, obs_logits, policy_kwargs


def test_an_explicit_precision_is_taken_and_a_cpu_without_bf16_gets_float32_without_timing(monkeypatch):
    monkeypatch.setattr(precision, "_samples_per_second", lambda p, seconds=1.0: pytest.fail("timed"))
    assert precision.choose_precision("bfloat16")[0] == "bfloat16"
    assert precision.choose_precision("auto", flags={"avx2", "fma"})[0] == "float32"
    assert precision.choose_precision("auto", device="cuda")[0] == "float32"


@pytest.mark.parametrize("fp32,bf16,want", [(1000, 1500, "bfloat16"), (1000, 1050, "float32"), (1000, 100, "float32")])
def test_on_a_bf16_cpu_the_faster_precision_wins_by_a_margin(monkeypatch, fp32, bf16, want):
    monkeypatch.setattr(precision, "_samples_per_second", lambda p, seconds=1.0: {"float32": fp32, "bfloat16": bf16}[p])
    monkeypatch.setattr(precision, "bf16_shown_to_learn", lambda results_dir=None, adversarial=False: (True, "shown"))
    choice, why = precision.choose_precision("auto", flags={"avx512_bf16"})
    assert choice == want and f"{fp32}" in why


def test_the_timing_ends_after_its_seconds_and_counts_the_passes_after_the_warm_up(monkeypatch):
    # a clock that moves 0.25 s per reading: the warm-up is not timed, then passes until a second has gone by
    # (a loop that restarts its clock would read it forever: the fake clock stops it after 50 readings)
    readings = iter([0.25 * i for i in range(50)])
    monkeypatch.setattr(precision.time, "perf_counter", lambda: next(readings))
    monkeypatch.setattr(torch, "rand", lambda *shape: torch.zeros(2, *shape[1:]))  # a small batch: fast
    rate = precision._samples_per_second("float32", seconds=1.0)
    # clock 0 at the start; passes end at readings 0.25, 0.5, 0.75, 1.0 (then 1.0 >= 1 s: stop); last read 1.25
    assert rate == pytest.approx(4 * 2 / 1.25)


def test_bf16_is_not_chosen_for_training_until_it_is_shown_to_learn_like_float32(monkeypatch, tmp_path):
    monkeypatch.setattr(precision, "_samples_per_second", lambda p, seconds=1.0: {"float32": 1000, "bfloat16": 1500}[p])
    monkeypatch.setattr(precision, "bf16_shown_to_learn", lambda results_dir=None, adversarial=False: (False, "no result yet"))
    choice, why = precision.choose_precision("auto", flags={"avx512_bf16"})
    assert choice == "float32" and "bfloat16 is faster, but no result yet" in why
    # a speed benchmark asks what bf16 would give, learning aside
    assert precision.choose_precision("auto", flags={"avx512_bf16"}, require_parity=False)[0] == "bfloat16"


def test_the_parity_gate_reads_the_benchmarks_verdict(tmp_path):
    shown, why = precision.bf16_shown_to_learn(tmp_path)
    assert not shown and "benchmarks.precision_parity" in why
    failing = {"parameters": {"verdict": {"passes": False, "why": "scores apart"}}}
    (tmp_path / "precision_parity_MsPacman.json").write_text(json.dumps(failing))
    assert not precision.bf16_shown_to_learn(tmp_path)[0]
    passing = {"parameters": {"verdict": {"passes": True, "why": "alike"}}}
    (tmp_path / "precision_parity_Breakout.json").write_text(json.dumps(passing))
    assert precision.bf16_shown_to_learn(tmp_path) == (True, "precision_parity_Breakout.json: alike")


@pytest.mark.parametrize("late32,late16,cos,between,passes", [
    (600, 560, 0.9999, 0.98, True),    # alike
    (600, 400, 0.9999, 0.98, False),   # bf16 learns clearly slower (1.5x)
    (400, 600, 0.9999, 0.98, True),    # bf16 ahead: no objection
    (600, 600, 0.97, 0.98, False),     # bf16 turns the gradient more than another batch does
    (600, float("nan"), 0.9999, 0.98, False),  # no bf16 games: no evidence
])
def test_parity_verdict(late32, late16, cos, between, passes):
    got, why = precision.parity_verdict(late32, late16, cos, between)
    assert got is passes and "float32/bf16" in why


def test_the_bf16_cnn_computes_nearly_the_float32_logits_and_returns_float32():
    policy = build_policy("bam", 9).eval()
    x = torch.rand(8, 4, 84, 84)
    with torch.no_grad():
        ref = obs_logits(policy, x)
        policy.features_extractor.precision = "bfloat16"
        low = obs_logits(policy, x)
    assert low.dtype == torch.float32
    assert not torch.equal(low, ref)  # it really computed in bf16
    assert torch.allclose(low, ref, atol=0.05 * ref.abs().max().item())


def test_loaded_and_built_policies_compute_in_float32():
    assert build_policy("nature", 4).features_extractor.precision == "float32"
    assert policy_kwargs("bam", "bfloat16")["features_extractor_kwargs"]["precision"] == "bfloat16"
    with pytest.raises(ValueError, match="unknown precision"):
        NatureCNN(gym.spaces.Box(0, 255, (4, 84, 84)), precision="auto")  # a run resolves auto before it builds


def _pgd_summary(bf16_rate: float, bf16_ce: float) -> "pd.DataFrame":
    import pandas as pd

    rows = [("MsPacman/bam_adv", "float32", 1.0, 0.0, 20.0), ("MsPacman/bam_adv", "float32_restart", 0.98, -0.02, 19.0),
            ("MsPacman/bam_adv", "bfloat16", bf16_rate, bf16_rate - 1.0, bf16_ce),
            ("Breakout/bam_adv", "float32", 1.0, 0.0, 10.0), ("Breakout/bam_adv", "bfloat16", 1.0, 0.0, 10.0)]
    return pd.DataFrame(rows, columns=["model", "arm", "fooling_rate", "minus_float32", "ce_clean_action"])


@pytest.mark.parametrize("rate,ce,passes", [(0.97, 19.0, True), (0.9, 20.0, False), (1.0, 17.0, False)])
def test_bf16_pgd_passes_when_it_fools_the_float32_network_about_as_often_and_as_hard(rate, ce, passes):
    ok, why = precision.pgd_verdict(_pgd_summary(rate, ce))
    assert ok is passes and "MsPacman/bam_adv" in why and "0.020" in why  # the restart's spread is reported


def test_an_adversarial_run_also_waits_for_the_pgd_verdict(tmp_path):
    (tmp_path / "precision_parity_MsPacman.json").write_text(json.dumps({"parameters": {"verdict": {"passes": True, "why": "alike"}}}))
    assert precision.bf16_shown_to_learn(tmp_path)[0]
    shown, why = precision.bf16_shown_to_learn(tmp_path, adversarial=True)
    assert not shown and "benchmarks.pgd_precision" in why
    (tmp_path / "pgd_precision.json").write_text(json.dumps({"parameters": {"verdict": {"passes": False, "why": "weaker"}}}))
    assert not precision.bf16_shown_to_learn(tmp_path, adversarial=True)[0]
    (tmp_path / "pgd_precision.json").write_text(json.dumps({"parameters": {"verdict": {"passes": True, "why": "as strong"}}}))
    assert precision.bf16_shown_to_learn(tmp_path, adversarial=True) == (True, "precision_parity_MsPacman.json: alike; pgd_precision.json: as strong")
