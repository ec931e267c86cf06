import pytest
import torch

from barrel_lib.attacks import check_epsilon, pgd
from barrel_lib.models import obs_logits


def test_pgd_flips_decisions_within_epsilon(nature_policy):
    x = torch.rand(16, 4, 84, 84)
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    result = pgd(fn, x, epsilon=0.1, steps=10)
    adv = result.adversarial
    assert adv.shape == x.shape
    assert (adv - x).abs().max() <= 0.1 + 1e-6
    assert adv.min() >= 0.0 and adv.max() <= 1.0
    with torch.no_grad():
        changed = fn(adv).argmax(1) != fn(x).argmax(1)
    assert torch.equal(changed, result.success)
    assert result.success.float().mean() >= 0.5


def test_larger_epsilon_succeeds_at_least_as_often(nature_policy):
    x = torch.rand(16, 4, 84, 84)
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    small = pgd(fn, x, 0.001, steps=10).success.float().mean()
    large = pgd(fn, x, 0.1, steps=10).success.float().mean()
    assert large >= small


@pytest.mark.parametrize("eps", [0.0, -0.1, 1.5, 25.5])
def test_epsilon_outside_unit_interval_is_refused(eps):
    with pytest.raises(ValueError, match=r"outside \(0, 1\]"):
        check_epsilon(eps)


def test_freezing_the_network_gives_the_same_examples_and_leaves_no_gradients(nature_policy):
    x = torch.rand(4, 4, 84, 84)
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    torch.manual_seed(1)
    plain = pgd(fn, x, 0.05, steps=5).adversarial
    for p in nature_policy.parameters():
        p.grad = None
    torch.manual_seed(1)
    fast = pgd(fn, x, 0.05, steps=5, network=nature_policy).adversarial
    torch.testing.assert_close(fast, plain)
    assert all(p.requires_grad and p.grad is None for p in nature_policy.parameters())
