"""Foolbox 3 L-inf PGD against any logits function, batched over states (the paper's attack)."""

from __future__ import annotations

from dataclasses import dataclass
from contextlib import contextmanager
from typing import Callable, Iterator

import foolbox as fb
import torch
from torch import nn

from barrel_lib.models import obs_logits

LogitsFn = Callable[[torch.Tensor], torch.Tensor]
"""Maps observations in [0, 1], float (N, 4, 84, 84), to action logits (N, n_actions)."""


@dataclass
class AttackResult:
    """Adversarial observations in [0, 1] and, per state, whether the argmax action changed."""

    adversarial: torch.Tensor
    success: torch.Tensor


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


def pgd(
    logits_fn: LogitsFn,
    obs: torch.Tensor,
    epsilon: float,
    steps: int = 40,
    rel_stepsize: float = 0.01 / 0.3,
    random_start: bool = True,
    labels: torch.Tensor | None = None,
    network: nn.Module | None = None,
) -> AttackResult:
    """Untargeted L-inf PGD on observations in [0, 1]; the label defaults to the clean argmax action.

    ``network``, the module behind ``logits_fn``, gets its parameter gradients switched off during the
    attack: Foolbox calls ``loss.backward()``, which would otherwise also compute (and accumulate) them,
    about 30% of the attack's time. The adversarial examples are the same either way.
    """
    check_epsilon(epsilon)
    obs = obs.float()
    with torch.no_grad():
        if labels is None:
            labels = logits_fn(obs).argmax(dim=1)
    fmodel = fb.PyTorchModel(_LogitsModule(logits_fn).eval(), bounds=(0.0, 1.0), device=obs.device)
    attack = fb.attacks.LinfPGD(rel_stepsize=rel_stepsize, steps=steps, random_start=random_start)
    with frozen(network):
        _, adversarial, success = attack(fmodel, obs, labels, epsilons=epsilon)
    return AttackResult(adversarial=adversarial.detach(), success=success.detach())


def pgd_policy(policy: nn.Module, obs: torch.Tensor, epsilon: float, steps: int = 40,
               labels: torch.Tensor | None = None) -> AttackResult:
    """PGD against an SB3 policy's action logits (its parameter gradients switched off meanwhile);
    ``labels`` default to the clean argmax actions."""
    return pgd(lambda o: obs_logits(policy, o), obs, epsilon, steps=steps, labels=labels, network=policy)
