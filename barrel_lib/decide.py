"""The one decision function: the agent's logits on a state, clean, attacked, or attacked and recovered.

Evaluation (whole games) and the defense tables (states) both call ``decide``; neither has its own loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.attacks import check_epsilon, pgd_policy
from barrel_lib.metrics import Decisions
from barrel_lib.models import obs_logits
from barrel_lib.recovery import VARIANTS, recover

PGD_STEPS = 40  # "PGD-40"; the step size is Foolbox's default for LinfPGD (0.01/0.3 of epsilon), not the paper's


@dataclass(frozen=True)
class Setting:
    """How the agent decides: attacked with L-inf PGD at ``epsilon`` (None: clean), then recovered with
    Algorithm 1's ``recovery`` reading (None: the plain policy acts)."""

    epsilon: float | None = None
    recovery: str | None = None
    pgd_steps: int = PGD_STEPS

    def __post_init__(self) -> None:
        if self.epsilon is not None:
            check_epsilon(self.epsilon)
        if self.recovery is not None and self.recovery not in VARIANTS:
            raise ValueError(f"unknown recovery variant {self.recovery!r}; valid: {', '.join(VARIANTS)}")
        if self.pgd_steps < 1:
            raise ValueError(f"pgd_steps must be at least 1, got {self.pgd_steps}")

    @property
    def slug(self) -> str:
        """A file-name label: ``clean``, ``pgd0.05``, ``pgd0.05-mask``, ``clean-mask`` (+ ``-s10`` if not PGD-40)."""
        s = "clean" if self.epsilon is None else f"pgd{self.epsilon:g}"
        s += f"-{self.recovery}" if self.recovery else ""
        return s + (f"-s{self.pgd_steps}" if self.epsilon is not None and self.pgd_steps != PGD_STEPS else "")


@dataclass
class Outcome:
    """Logits of one batch of states: clean, attacked (if attacked), recovered (if recovering)."""

    clean: torch.Tensor
    attacked: torch.Tensor | None = None
    recovered: torch.Tensor | None = None
    adversarial: torch.Tensor | None = None

    @property
    def acted(self) -> torch.Tensor:
        """The logits the agent acts on in this setting."""
        return next(t for t in (self.recovered, self.attacked, self.clean) if t is not None)

    def decisions(self) -> Decisions:
        """The per-state actions the defense metrics count (needs an attacked and recovered outcome)."""
        if self.attacked is None or self.recovered is None:
            raise ValueError("defense metrics need an attacked and recovered setting (epsilon and recovery)")
        return Decisions.from_logits(self.clean, self.attacked, self.recovered)


def decide(policy: ActorCriticPolicy, obs: torch.Tensor, setting: Setting) -> Outcome:
    """Logits for observations (uint8 or [0, 255] float, (N, 4, 84, 84)) under ``setting``.

    The attack's label is the clean argmax action; recovery acts on the attacked observations (on the clean
    ones when nothing is attacked, which measures what recovery costs).
    """
    x = obs.to(policy.device).float() / 255.0
    with torch.no_grad():
        out = Outcome(clean=obs_logits(policy, x))
    seen = x
    if setting.epsilon is not None:
        labels = out.clean.argmax(1)  # the clean argmax action, already computed: no second clean forward
        out.adversarial = seen = pgd_policy(policy, x, setting.epsilon, setting.pgd_steps, labels).adversarial
        with torch.no_grad():
            out.attacked = obs_logits(policy, seen)
    if setting.recovery is not None:
        with torch.no_grad():
            out.recovered = recover(policy, seen, setting.recovery)
    return out
