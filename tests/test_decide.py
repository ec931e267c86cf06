"""The one decision function behind evaluation and the defense tables."""

import pytest
import torch

from barrel_lib.method.decide import Setting, decide
from barrel_lib.method.models import obs_logits
from barrel_lib.method.recovery import recover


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
    d = out.decisions()  # nothing attacked: the attacked action is the clean one, recovery acts on it
    assert (d.attacked == d.clean).all()
    assert (d.recovered == out.recovered.argmax(1).numpy()).all()


@pytest.mark.parametrize("bad,match", [(dict(epsilon=2.0), "outside"), (dict(recovery="soft"), "unknown recovery"),
                                       (dict(epsilon=0.1, pgd_steps=0), "steps must be at least 1"),
                                       (dict(epsilon=0.1, attack="cw"), "unknown attack"),
                                       (dict(epsilon=0.1, restarts=0), "restarts"),
                                       (dict(epsilon=0.1, adaptive=True), "adaptive"),
                                       (dict(source="nature_adv"), "needs an epsilon"),
                                       (dict(epsilon=0.1, recovery="mask", adaptive=True, source="nature"), "not both"),
                                       (dict(epsilon=0.1, source="../nature"), "not an agent's name")])
def test_bad_settings_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        Setting(**bad)


def test_slugs_name_the_setting():
    assert Setting().slug == "clean" and Setting(0.05).slug == "pgd0.05"
    assert Setting(0.1, "mask").slug == "pgd0.1-mask" and Setting(0.1, pgd_steps=10).slug == "pgd0.1-s10"
    assert Setting(0.1, attack="fgsm", pgd_steps=10).slug == "fgsm0.1"
    assert Setting(0.1, "mask", restarts=3, adaptive=True).slug == "pgd0.1-mask-r3-adaptive"
    assert Setting(0.05, attack="l2_pgd").slug == "l2pgd0.05" and Setting(0.05, attack="noise").slug == "noise0.05"
    assert Setting(0.05, attack="mad").slug == "mad0.05" and Setting(0.05, attack="mad", pgd_steps=10).slug == "mad0.05-s10"
    assert Setting(0.05, "mask", source="nature_adv").slug == "pgd0.05-mask-fromnature_adv"


def test_without_recovery_the_recovered_action_is_the_attacked_one(nature_policy, obs):
    out = decide(nature_policy, obs, Setting(0.05, pgd_steps=2))
    d = out.decisions()
    assert (d.recovered == d.attacked).all() and out.polarization is None


def test_all_readings_share_one_attack_and_report_polarization(bam_policy, obs):
    from barrel_lib.method.recovery import VARIANTS

    out = decide(bam_policy, obs, Setting(0.05, "mask", pgd_steps=2), readings=VARIANTS)
    assert set(out.recovered_by) == set(VARIANTS)
    with torch.no_grad():
        for r in VARIANTS:
            torch.testing.assert_close(out.recovered_by[r], recover(bam_policy, out.adversarial, r))
    assert torch.equal(out.recovered, out.recovered_by["mask"])
    assert out.polarization.shape == (6,) and bool(((out.polarization >= 0) & (out.polarization <= 1)).all())


def test_adaptive_attack_aims_at_the_recovered_policy(bam_policy, obs):
    torch.manual_seed(0)
    x = obs.float() / 255
    plain = decide(bam_policy, obs, Setting(0.1, "mask", pgd_steps=10))
    torch.manual_seed(0)
    adaptive = decide(bam_policy, obs, Setting(0.1, "mask", pgd_steps=10, adaptive=True))
    assert (adaptive.adversarial - x).abs().max() <= 0.1 + 1e-6
    clean = plain.clean.argmax(1)
    # the adaptive attack fools the recovered policy at least as often as the attack on the plain policy does
    assert (adaptive.recovered.argmax(1) != clean).sum() >= (plain.recovered.argmax(1) != clean).sum()


def test_a_transfer_attack_is_crafted_on_the_source_and_never_queries_the_target(bam_policy, nature_policy, obs):
    """The examples are the source's own PGD examples (same random start), against the source's clean action;
    the deciding policy only acts on them."""
    from barrel_lib.method.attacks import Attack

    x = obs.float() / 255
    setting = Setting(0.05, "mask", pgd_steps=5, source="nature")
    calls = []
    hook = bam_policy.features_extractor.register_forward_hook(lambda *a: calls.append(a[1][0].shape[0]))
    torch.manual_seed(3)
    out = decide(bam_policy, obs, setting, source=nature_policy)
    hook.remove()
    torch.manual_seed(3)
    with torch.no_grad():
        labels = obs_logits(nature_policy, x).argmax(1)
    own = Attack("linf_pgd", 0.05, 5)(lambda o: obs_logits(nature_policy, o), x, labels, network=nature_policy)
    torch.testing.assert_close(out.adversarial, own.adversarial)
    assert (out.adversarial - x).abs().max() <= 0.05 + 1e-6
    # the target ran forward passes only on the clean states, the adversarial ones and recovery's (no gradients)
    assert len(calls) <= 4 and all(n == len(obs) for n in calls)
    with torch.no_grad():
        torch.testing.assert_close(out.attacked, obs_logits(bam_policy, out.adversarial))
        torch.testing.assert_close(out.recovered, recover(bam_policy, out.adversarial, "mask"))


def test_a_transfer_setting_needs_its_source_policy_and_only_it(bam_policy, nature_policy, obs):
    with pytest.raises(ValueError, match="pass that agent's policy as source"):
        decide(bam_policy, obs, Setting(0.05, source="nature"))
    with pytest.raises(ValueError, match="no transfer attack"):
        decide(bam_policy, obs, Setting(0.05), source=nature_policy)
