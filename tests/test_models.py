import gymnasium as gym
import pytest
import torch

from barrel_lib.models import BAM, NatureCNN, PAPER_PARAMETER_COUNTS, count_parameters, parameter_counts, policy_kwargs

OBS = gym.spaces.Box(0, 255, (4, 84, 84), dtype="uint8")


def test_bam_has_the_papers_1993_parameters():
    assert count_parameters(BAM(32)) == 1993
    assert PAPER_PARAMETER_COUNTS["bam"] - PAPER_PARAMETER_COUNTS["nature"] == 1993


def test_parameter_counts_match_sb3_cnn_policy():
    nature, bam = parameter_counts("nature", 4), parameter_counts("bam", 4)
    assert nature["policy"] == 1_686_693  # SB3 CnnPolicy on Breakout's 4 actions
    assert bam["policy"] - nature["policy"] == 1993
    assert nature["paper"] == 2_246_416


def test_nature_cnn_layers_and_shapes():
    cnn = NatureCNN(OBS)
    convs = [m for m in cnn.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (32, (8, 8), (4, 4)), (64, (4, 4), (2, 2)), (64, (3, 3), (1, 1))]
    assert cnn(torch.rand(3, 4, 84, 84)).shape == (3, 512)


def test_bam_algebra_by_hand():
    bam = BAM(32)
    f = torch.rand(2, 32, 20, 20)
    mc = bam.channel.mlp(f.mean(dim=(2, 3)))[:, :, None, None]
    ms = bam.spatial.net(f)
    m = torch.sigmoid(mc + ms)
    assert m.shape == (2, 32, 20, 20)
    torch.testing.assert_close(bam.attention(f), m)
    torch.testing.assert_close(bam(f), f + f * m)


def test_intermediates_agree_with_forward():
    cnn = NatureCNN(OBS, bam=True)
    x = torch.rand(2, 4, 84, 84)
    parts = cnn.intermediates(x)
    assert parts.F.shape == (2, 32, 20, 20) and parts.M.shape == (2, 32, 20, 20)
    assert torch.all((parts.M > 0) & (parts.M < 1))
    torch.testing.assert_close(parts.bam_out, parts.F + parts.F * parts.M)
    torch.testing.assert_close(parts.features, cnn(x))


def test_nature_cnn_has_no_attention():
    parts = NatureCNN(OBS).intermediates(torch.rand(1, 4, 84, 84))
    assert parts.M is None
    torch.testing.assert_close(parts.bam_out, parts.F)


def test_unknown_architecture_lists_valid_ones():
    with pytest.raises(ValueError, match="nature, bam"):
        policy_kwargs("resnet")
