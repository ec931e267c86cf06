"""Precision per machine: the choice, the bf16 CNN against float32, and float32 wherever a checkpoint is loaded."""

import pytest
import torch

import barrel_lib.precision as precision
import gymnasium as gym

from barrel_lib.models import NatureCNN, build_policy, obs_logits, policy_kwargs


def test_an_explicit_precision_is_taken_and_a_cpu_without_bf16_gets_float32_without_timing(monkeypatch):
    monkeypatch.setattr(precision, "_samples_per_second", lambda p, seconds=1.0: pytest.fail("timed"))
    assert precision.choose_precision("bfloat16")[0] == "bfloat16"
    assert precision.choose_precision("auto", flags={"avx2", "fma"})[0] == "float32"
    assert precision.choose_precision("auto", device="cuda")[0] == "float32"


@pytest.mark.parametrize("fp32,bf16,want", [(1000, 1500, "bfloat16"), (1000, 1050, "float32"), (1000, 100, "float32")])
def test_on_a_bf16_cpu_the_faster_precision_wins_by_a_margin(monkeypatch, fp32, bf16, want):
    monkeypatch.setattr(precision, "_samples_per_second", lambda p, seconds=1.0: {"float32": fp32, "bfloat16": bf16}[p])
    choice, why = precision.choose_precision("auto", flags={"avx512_bf16"})
    assert choice == want and f"{fp32}" in why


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
