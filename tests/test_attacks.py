import pytest
import torch

import math

from barrel_lib.method.attacks import ATTACKS, Attack, check_epsilon, frozen, linf_pgd_examples
from barrel_lib.method.models import obs_logits


def test_pgd_flips_decisions_within_epsilon(nature_policy):
    x = torch.rand(16, 4, 84, 84)
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    result = Attack("linf_pgd", 0.1, steps=10)(fn, x)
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
    small = Attack("linf_pgd", 0.001, steps=10)(fn, x).success.float().mean()
    large = Attack("linf_pgd", 0.1, steps=10)(fn, x).success.float().mean()
    assert large >= small


@pytest.mark.parametrize("eps", [0.0, -0.1, 1.5, 25.5])
def test_epsilon_outside_unit_interval_is_refused(eps):
    with pytest.raises(ValueError, match=r"outside \(0, 1\]"):
        check_epsilon(eps)


def test_freezing_the_network_gives_the_same_examples_and_leaves_no_gradients(nature_policy):
    x = torch.rand(4, 4, 84, 84)
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    torch.manual_seed(1)
    plain = Attack("linf_pgd", 0.05, steps=5)(fn, x).adversarial
    for p in nature_policy.parameters():
        p.grad = None
    torch.manual_seed(1)
    fast = Attack("linf_pgd", 0.05, steps=5)(fn, x, network=nature_policy).adversarial
    torch.testing.assert_close(fast, plain)
    assert all(p.requires_grad and p.grad is None for p in nature_policy.parameters())


@pytest.mark.parametrize("kind", ATTACKS)
def test_every_attack_stays_in_its_budget_and_reports_success_honestly(nature_policy, kind):
    torch.manual_seed(0)
    x = torch.rand(8, 4, 84, 84)
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    result = Attack(kind, 0.05, steps=5)(fn, x, network=nature_policy)
    norms = result.norms(x)
    if kind == "l2_pgd":  # radius eps * sqrt(d): the norm of moving every value by eps
        assert norms["l2"].max() <= 0.05 * math.sqrt(x[0].numel()) * (1 + 1e-4)
    else:
        assert norms["linf"].max() <= 0.05 + 1e-6
    assert result.adversarial.min() >= 0.0 and result.adversarial.max() <= 1.0
    with torch.no_grad():
        changed = fn(result.adversarial).argmax(1) != fn(x).argmax(1)
    assert torch.equal(changed, result.success)


def test_noise_is_weaker_than_pgd_and_fgsm_moves_every_value_by_epsilon(nature_policy):
    torch.manual_seed(0)
    x = torch.rand(32, 4, 84, 84) * 0.5 + 0.25  # away from the bounds, so no value is clipped
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    noise = Attack("noise", 0.05)(fn, x).success.float().mean()
    strong = Attack("linf_pgd", 0.05, steps=10)(fn, x).success.float().mean()
    assert strong > noise
    fgsm = Attack("fgsm", 0.05)(fn, x).adversarial
    torch.testing.assert_close((fgsm - x).abs(), torch.full_like(x, 0.05), atol=1e-5, rtol=0)


def test_restarts_only_add_successes(nature_policy):
    x = torch.rand(16, 4, 84, 84)
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    torch.manual_seed(3)
    one = Attack("linf_pgd", 0.003, steps=2)(fn, x)
    torch.manual_seed(3)
    three = Attack("linf_pgd", 0.003, steps=2, restarts=3)(fn, x)
    assert bool((three.success >= one.success).all())  # the first run is the same; later runs only add
    with torch.no_grad():
        assert torch.equal(fn(three.adversarial).argmax(1) != fn(x).argmax(1), three.success)


@pytest.mark.parametrize("bad,match", [(dict(kind="cw"), "unknown attack"), (dict(restarts=0), "restarts must be"),
                                       (dict(steps=0), "steps must be"), (dict(epsilon=25.5), "outside")])
def test_bad_attacks_are_refused_when_they_are_made(bad, match):
    with pytest.raises(ValueError, match=match):
        Attack(**(dict(kind="linf_pgd", epsilon=0.1) | bad))


@pytest.mark.parametrize("eps", [0.01, 0.1])
def test_the_examples_without_foolbox_are_bitwise_foolboxs(nature_policy, eps):
    obs = torch.rand(4, 4, 84, 84, generator=torch.Generator().manual_seed(5))
    fn = lambda o: obs_logits(nature_policy, o)
    with torch.no_grad():
        labels = fn(obs).argmax(1)
    torch.manual_seed(11)
    ours_ref = Attack("linf_pgd", eps, steps=5)(fn, obs, labels, network=nature_policy).adversarial
    torch.manual_seed(11)
    with frozen(nature_policy):
        direct = linf_pgd_examples(fn, obs, labels, eps, steps=5)
    assert torch.equal(direct, ours_ref)
    torch.manual_seed(12)  # another random start gives other examples: the equality above is not vacuous
    with frozen(nature_policy):
        assert not torch.equal(linf_pgd_examples(fn, obs, labels, eps, steps=5), ours_ref)


def test_mad_raises_the_action_distributions_kl_beyond_noise_and_with_more_steps(nature_policy):
    """MAD maximises KL(pi(.|s) || pi(.|s + delta)): on the same states it ends farther from the clean
    distribution than noise of its size, and 20 steps farther than 2."""
    from barrel_lib.method.attacks import action_kl

    torch.manual_seed(0)
    x = torch.rand(16, 4, 84, 84) * 0.5 + 0.25
    fn = lambda o: obs_logits(nature_policy, o)  # noqa: E731
    kl = {}
    for name, attack in (("noise", Attack("noise", 0.05)), ("mad2", Attack("mad", 0.05, steps=2)),
                         ("mad20", Attack("mad", 0.05, steps=20))):
        torch.manual_seed(1)
        kl[name] = action_kl(fn, x, attack(fn, x, network=nature_policy).adversarial).mean().item()
    assert kl["mad20"] > kl["mad2"] > kl["noise"] >= 0.0, kl
    assert all(p.requires_grad and p.grad is None for p in nature_policy.parameters())
