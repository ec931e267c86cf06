import gymnasium as gym
import pytest
import torch

from stable_baselines3.common.policies import ActorCriticCnnPolicy

from barrel_lib.core import paper
from barrel_lib.method.models import BAM, NatureCNN, count_parameters, parameter_counts, policy_kwargs

OBS = gym.spaces.Box(0, 255, (4, 84, 84), dtype="uint8")


def test_bam_adds_exactly_the_difference_of_the_papers_two_totals():
    totals = paper.parameter_totals()
    assert count_parameters(BAM(32)) == totals["bam"] - totals["nature"]
    nature, bam = parameter_counts("nature", 4), parameter_counts("bam", 4)
    assert bam["policy"] - nature["policy"] == totals["bam"] - totals["nature"]


@pytest.mark.parametrize("n_actions", [4, 6, 9])
def test_our_nature_cnn_policy_has_as_many_parameters_as_stock_sb3_cnn_policy(n_actions):
    stock = ActorCriticCnnPolicy(OBS, gym.spaces.Discrete(n_actions), lambda _: 0.0)
    assert parameter_counts("nature", n_actions)["policy"] == count_parameters(stock)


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


def test_the_two_bam_forms_share_parameters_but_not_the_gate():
    f = torch.rand(2, 32, 20, 20)
    s, p = BAM(32, form="sum"), BAM(32, form="product")
    p.load_state_dict(s.state_dict())
    assert count_parameters(p) == count_parameters(s) == 1993
    mc, ms = s.channel(f), s.spatial(f)
    assert torch.allclose(s.attention(f), torch.sigmoid(mc + ms)) and torch.allclose(p.attention(f), torch.sigmoid(mc * ms))
    assert not torch.allclose(s(f), p(f))
    with pytest.raises(ValueError, match="unknown BAM form"):
        BAM(32, form="max")


def test_the_channels_last_input_layout_computes_the_same_function_as_the_stock_one():
    torch.manual_seed(0)
    net = NatureCNN(gym.spaces.Box(0, 255, (4, 84, 84), dtype="uint8"), bam=True)
    x = torch.rand(4, 4, 84, 84)
    fast = net(x)
    net.channels_last = False
    stock = net(x)
    assert torch.allclose(fast, stock, atol=1e-5) and fast.abs().sum() > 0
