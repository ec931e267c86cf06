import pytest
import torch

from barrel_lib.method.models import obs_logits
from barrel_lib.method.recovery import recover, recover_features, recovered_activations


def constant_attention(policy, logit: float) -> float:
    """Zero the BAM weights and set the spatial output bias, so that M = sigmoid(logit) everywhere."""
    bam = policy.features_extractor.bam
    with torch.no_grad():
        for p in bam.parameters():
            p.zero_()
        bam.spatial.net[-1].bias.fill_(logit)
    return torch.sigmoid(torch.tensor(logit)).item()


def test_variants_by_hand(bam_policy):
    m = constant_attention(bam_policy, 0.7)
    fe = bam_policy.features_extractor
    x = torch.rand(3, 4, 84, 84)
    f = fe.conv1(x)
    torch.testing.assert_close(recovered_activations(fe, x, "mask"), f * m)
    torch.testing.assert_close(recovered_activations(fe, x, "literal"), f * (f + f * m))
    # mask: F*M goes through BAM again (x (1 + m)), then conv2 on
    torch.testing.assert_close(recover_features(fe, x, "mask"), fe.after_bam(f * m * (1 + m)))
    # mask-skip: F*M straight to conv2
    torch.testing.assert_close(recover_features(fe, x, "mask-skip"), fe.after_bam(f * m))
    torch.testing.assert_close(recover_features(fe, x, "literal"), fe.after_bam(f * (f + f * m) * (1 + m)))
    # literal-skip: F times BAM's output straight to conv2
    torch.testing.assert_close(recover_features(fe, x, "literal-skip"), fe.after_bam(f * (f + f * m)))


def test_full_attention_mask_skip_is_identity_of_plain_conv_stack(bam_policy):
    constant_attention(bam_policy, 50.0)  # M == 1: pruning removes nothing
    fe = bam_policy.features_extractor
    x = torch.rand(2, 4, 84, 84)
    torch.testing.assert_close(recover_features(fe, x, "mask-skip"), fe.after_bam(fe.conv1(x)))


def test_recover_returns_logits_and_differs_from_plain(bam_policy):
    x = torch.rand(4, 4, 84, 84)
    logits = recover(bam_policy, x)
    assert logits.shape == (4, 4)
    assert not torch.allclose(logits, obs_logits(bam_policy, x))


def test_recover_refuses_nature_cnn_and_unknown_variant(nature_policy, bam_policy):
    x = torch.rand(1, 4, 84, 84)
    with pytest.raises(ValueError, match="BAM"):
        recover(nature_policy, x)
    with pytest.raises(ValueError, match="mask, mask-skip, literal, literal-skip"):
        recover(bam_policy, x, "prune")


def test_the_perturbation_measure_does_not_count_shrinking_as_removal(monkeypatch):
    import torch

    from barrel_lib.report.figures import perturbation_kept
    from barrel_lib.method.models import BAM
    from barrel_lib.analysis.tables import defense_states

    states, _ = defense_states("MsPacman", episodes=1, max_states=4)
    got = perturbation_kept("MsPacman", states, 0.1, "mask")
    assert len(got) == 4 and (got.before > 0).all() and (got.after > 0).all()
    # a map that shrinks every activation by the same factor removes nothing: kept is 1
    monkeypatch.setattr(BAM, "attention", lambda self, f: torch.full_like(f, 0.3))
    flat = perturbation_kept("MsPacman", states, 0.1, "mask")
    assert abs(flat.kept - 1).max() < 1e-5
