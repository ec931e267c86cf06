"""Attacks on any logits function, batched over states: Foolbox 3's L-inf PGD (the paper's attack), and for
the chapters beyond the paper FGSM, L2 PGD, uniform noise of the same size and MAD (the robust-RL literature's
KL-maximising attack on the action distribution), with random restarts.

Budgets are per observation value, in units of observations scaled to [0, 1], for every kind: L-inf
attacks and noise move each value by at most ``epsilon``; L2 PGD gets the L2 radius ``epsilon * sqrt(d)``
(d = 4 * 84 * 84 values), the norm of a perturbation that moves every value by ``epsilon``, which is where
L-inf PGD's sign steps put nearly all values (``AttackResult.norms`` and the state cells' ``l2`` show how near).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from contextlib import contextmanager
from typing import Callable, Iterator

import foolbox as fb
import torch
from torch import nn

from barrel_lib.method.models import obs_logits

LogitsFn = Callable[[torch.Tensor], torch.Tensor]
"""Maps observations in [0, 1], float (N, 4, 84, 84), to action logits (N, n_actions)."""


ATTACKS = ("linf_pgd", "fgsm", "l2_pgd", "noise", "mad")
"""Attack kinds: L-inf PGD (the paper's), FGSM (one signed-gradient step of size eps), L2 PGD, uniform noise,
MAD (L-inf PGD on the KL divergence of the action distribution, ``mad_examples``)."""
ATTACK_LABELS = {"linf_pgd": "L-inf PGD (the paper's attack)", "fgsm": "FGSM (one signed step)",
                 "l2_pgd": "L2 PGD (radius eps * sqrt(d))", "noise": "uniform noise in [-eps, eps]",
                 "mad": "MAD (PGD on the action distribution's KL)"}


@dataclass
class AttackResult:
    """Adversarial observations in [0, 1] and, per state, whether the argmax action changed."""

    adversarial: torch.Tensor
    success: torch.Tensor

    def norms(self, obs: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per state, the L-inf and L2 norms of the perturbation from ``obs`` (in [0, 1])."""
        delta = (self.adversarial - obs.float()).flatten(1)
        return {"linf": delta.abs().amax(1), "l2": delta.norm(dim=1)}


class _LogitsModule(nn.Module):
    """Wraps a logits function as the ``nn.Module`` Foolbox's ``PyTorchModel`` expects."""

    def __init__(self, fn: LogitsFn) -> None:
        super().__init__()
        self.fn = fn

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fn(x)


@contextmanager
def frozen(network: nn.Module | None) -> Iterator[None]:
    """Switch off the parameter gradients of ``network`` (if any) inside the block, then restore them."""
    params = [p for p in network.parameters() if p.requires_grad] if network is not None else []
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


def check_epsilon(epsilon: float) -> float:
    """Return ``epsilon`` if it lies in (0, 1] (observation units scaled to [0, 1]), else raise."""
    if not 0.0 < epsilon <= 1.0:
        raise ValueError(
            f"epsilon {epsilon} is outside (0, 1]: it is in units of observations scaled to [0, 1] "
            "(0.1 is 25.5 grey levels)"
        )
    return epsilon


def check_attack(kind: str) -> str:
    """Return ``kind`` if it is a known attack, else raise an error listing them."""
    if kind not in ATTACKS:
        raise ValueError(f"unknown attack {kind!r}; valid: {', '.join(ATTACKS)}")
    return kind


def _foolbox_attack(kind: str, steps: int, rel_stepsize: float | None, random_start: bool):
    if kind == "linf_pgd":
        return fb.attacks.LinfPGD(rel_stepsize=0.01 / 0.3 if rel_stepsize is None else rel_stepsize, steps=steps,
                                  random_start=random_start)
    if kind == "l2_pgd":
        return fb.attacks.L2PGD(rel_stepsize=0.025 if rel_stepsize is None else rel_stepsize, steps=steps,
                                random_start=random_start)
    return fb.attacks.FGSM()  # one step of size epsilon from the clean state


@dataclass(frozen=True)
class Attack:
    """One untargeted attack: its ``kind`` (``ATTACKS``), budget ``epsilon`` (per observation value, in [0, 1]
    units), ``steps`` (PGD), ``restarts``, PGD's ``rel_stepsize`` (None: Foolbox's default for the kind) and
    ``random_start``. Validated once, here; called on a logits function and observations in [0, 1], as a
    Foolbox 3 attack object is called on a model and inputs.
    """

    kind: str
    epsilon: float
    steps: int = 40
    restarts: int = 1
    rel_stepsize: float | None = None
    random_start: bool = True

    def __post_init__(self) -> None:
        check_attack(self.kind)
        check_epsilon(self.epsilon)
        for name in ("steps", "restarts"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")

    def __call__(self, logits_fn: LogitsFn, obs: torch.Tensor, labels: torch.Tensor | None = None,
                 network: nn.Module | None = None) -> AttackResult:
        """Attack observations in [0, 1]; the label defaults to the clean argmax action.

        With ``restarts`` > 1 the attack runs again from new random starts (new noise for ``noise``) on the
        states it has not yet fooled, and a state counts as fooled if any run fooled it. ``network``, the
        module behind ``logits_fn``, gets its parameter gradients switched off during the attack: Foolbox
        calls ``loss.backward()``, which would otherwise also compute (and accumulate) them, about 30% of the
        attack's time. The adversarial examples are the same either way.
        """
        kind, epsilon = self.kind, self.epsilon
        obs = obs.float()
        with torch.no_grad():
            if labels is None:
                labels = logits_fn(obs).argmax(dim=1)
        fmodel = fb.PyTorchModel(_LogitsModule(logits_fn).eval(), bounds=(0.0, 1.0), device=obs.device)
        radius = epsilon * math.sqrt(obs[0].numel()) if kind == "l2_pgd" else epsilon
        best: AttackResult | None = None
        for _ in range(self.restarts if kind != "fgsm" else 1):  # FGSM is deterministic: a restart repeats it
            todo = slice(None) if best is None else ~best.success
            x, y = obs[todo], labels[todo]
            if kind in ("noise", "mad"):
                if kind == "noise":
                    adv = (x + torch.empty_like(x).uniform_(-epsilon, epsilon)).clamp(0.0, 1.0)
                else:
                    with frozen(network):
                        adv = mad_examples(logits_fn, x, epsilon, self.steps, 0.01 / 0.3 if self.rel_stepsize is None
                                           else self.rel_stepsize, self.random_start)
                with torch.no_grad():
                    ok = logits_fn(adv).argmax(1) != y
            else:
                with frozen(network):
                    _, adv, ok = _foolbox_attack(kind, self.steps, self.rel_stepsize, self.random_start)(
                        fmodel, x, y, epsilons=radius)
            adv, ok = adv.detach(), ok.detach()
            if best is None:
                best = AttackResult(adversarial=adv, success=ok)
            else:
                best.adversarial[todo] = torch.where(ok[:, None, None, None], adv, best.adversarial[todo])
                best.success[todo] = ok
            if bool(best.success.all()):
                break
        return best


def pgd_policy(policy: nn.Module, obs: torch.Tensor, epsilon: float, steps: int = 40,
               labels: torch.Tensor | None = None) -> AttackResult:
    """The paper's L-inf PGD against an SB3 policy's action logits (its parameter gradients switched off
    meanwhile); ``labels`` default to the clean argmax actions."""
    return Attack("linf_pgd", epsilon, steps)(lambda o: obs_logits(policy, o), obs, labels, network=policy)


def linf_pgd_examples(logits_fn: LogitsFn, obs: torch.Tensor, labels: torch.Tensor, epsilon: float,
                      steps: int = 40, rel_stepsize: float = 0.01 / 0.3) -> torch.Tensor:
    """The examples of Foolbox's ``LinfPGD`` (random start), op for op, without Foolbox's wrappers or its last
    forward pass (the success check, which adversarial training does not use).

    Same draws from torch's global generator, same float operations in the same order, so with the same
    generator state the examples are bitwise Foolbox's (``tests/test_attacks.py`` checks it); Foolbox stays
    the reference and the attack of every table. Call it with the network's parameter gradients off
    (``frozen``), as ``attack`` does.
    """
    x0 = obs.float()
    stepsize = rel_stepsize * epsilon
    # LinfBaseGradientDescent.get_random_start, then ep.clip to the model bounds (0, 1)
    x = x0 + (torch.rand(x0.shape, dtype=x0.dtype, device=x0.device) * (epsilon - -epsilon) + -epsilon)
    x = x.clamp(0.0, 1.0)
    for _ in range(steps):
        xg = x.clone().requires_grad_()  # eagerpy's value_and_grad
        torch.nn.functional.cross_entropy(logits_fn(xg), labels, reduction="none").sum().backward()
        x = x + 1.0 * (stepsize * xg.grad.sign())  # gradient_step_sign * GDOptimizer(sign(gradient))
        x = x0 + (x - x0).clamp(-epsilon, epsilon)  # project
        x = x.clamp(0.0, 1.0)
    return (x0 + (x - x0).clamp(-epsilon, epsilon)).detach()  # FixedEpsilonAttack's clip_perturbation


def action_kl(logits_fn: LogitsFn, obs: torch.Tensor, adv: torch.Tensor) -> torch.Tensor:
    """Per state, KL(pi(.|obs) || pi(.|adv)) of the action distributions the logits give (nats): the loss MAD
    maximises."""
    with torch.no_grad():
        logp, logq = (torch.log_softmax(logits_fn(o.float()), dim=1) for o in (obs, adv))
        return (logp.exp() * (logp - logq)).sum(1)


def mad_examples(logits_fn: LogitsFn, obs: torch.Tensor, epsilon: float, steps: int = 40,
                 rel_stepsize: float = 0.01 / 0.3, random_start: bool = True) -> torch.Tensor:
    """MAD, the maximal action difference attack of SA-PPO's evaluation (Zhang et al., 2020): L-inf PGD with sign
    steps of ``rel_stepsize * epsilon`` that maximises KL(pi(.|s) || pi(.|s + delta)), the divergence of the
    attacked action distribution from the clean one, needing no label. The KL and its gradient are 0 at the
    clean state, so the walk starts from a uniform random point of the budget (``random_start``, as PGD's)."""
    x0 = obs.float()
    with torch.no_grad():
        logp = torch.log_softmax(logits_fn(x0), dim=1)
    stepsize = rel_stepsize * epsilon
    x = (x0 + torch.empty_like(x0).uniform_(-epsilon, epsilon)).clamp(0.0, 1.0) if random_start else x0.clone()
    for _ in range(steps):
        xg = x.clone().requires_grad_()
        logq = torch.log_softmax(logits_fn(xg), dim=1)
        (logp.exp() * (logp - logq)).sum().backward()
        x = x + stepsize * xg.grad.sign()
        x = (x0 + (x - x0).clamp(-epsilon, epsilon)).clamp(0.0, 1.0)
    return x.detach()
