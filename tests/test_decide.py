"""The one decision function behind evaluation and the defense tables."""

import pytest
import torch

from barrel_lib.decide import Setting, decide
from barrel_lib.models import obs_logits
from barrel_lib.recovery import recover


@pytest.fixture
def obs():
    return (torch.rand(6, 4, 84, 84) * 255).to(torch.uint8)


def test_clean_setting_acts_on_the_clean_logits(bam_policy, obs):
    out = decide(bam_policy, obs, Setting())
    with torch.no_grad():
        assert torch.equal(out.acted, obs_logits(bam_policy, obs.float() / 255))
    assert out.attacked is None and out.recovered is None


def test_attacked_and_recovered_setting_gives_all_three_and_stays_in_the_ball(bam_policy, obs):
    out = decide(bam_policy, obs, Setting(0.05, "mask", pgd_steps=3))
    assert (out.adversarial - obs.float() / 255).abs().max() <= 0.05 + 1e-6
    with torch.no_grad():
        assert torch.allclose(out.recovered, recover(bam_policy, out.adversarial, "mask"))
    assert torch.equal(out.acted, out.recovered)
    d = out.decisions()
    assert d.clean.shape == d.attacked.shape == d.recovered.shape == (6,)


def test_recovery_without_attack_acts_on_the_clean_state(bam_policy, obs):
    out = decide(bam_policy, obs, Setting(recovery="mask-skip"))
    with torch.no_grad():
        assert torch.allclose(out.acted, recover(bam_policy, obs.float() / 255, "mask-skip"))
    with pytest.raises(ValueError, match="attacked and recovered"):
        out.decisions()


@pytest.mark.parametrize("bad,match", [(dict(epsilon=2.0), "outside"), (dict(recovery="soft"), "unknown recovery"),
                                       (dict(epsilon=0.1, pgd_steps=0), "pgd_steps")])
def test_bad_settings_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        Setting(**bad)


def test_slugs_name_the_setting():
    assert Setting().slug == "clean" and Setting(0.05).slug == "pgd0.05"
    assert Setting(0.1, "mask").slug == "pgd0.1-mask" and Setting(0.1, pgd_steps=10).slug == "pgd0.1-s10"
