"""The one decision function: the agent's logits on a state, clean, attacked, or attacked and recovered.

Evaluation (whole games) and the defense tables (states) both call ``decide``; neither has its own loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.method.attacks import Attack, check_attack
from barrel_lib.method.metrics import Decisions
from barrel_lib.method.metrics import polarization_per_state
from barrel_lib.method.models import obs_logits
from barrel_lib.method.recovery import VARIANTS, recover

PGD_STEPS = 40  # "PGD-40"; the step size is Foolbox's default for LinfPGD (0.01/0.3 of epsilon), not the paper's


SLUG_PREFIX = {"linf_pgd": "pgd", "fgsm": "fgsm", "l2_pgd": "l2pgd", "noise": "noise", "mad": "mad"}
ITERATIVE = ("linf_pgd", "l2_pgd", "mad")  # the attacks with a step count (named in the slug unless PGD-40's 40)


@dataclass(frozen=True)
class Setting:
    """How the agent decides: attacked at ``epsilon`` (None: clean), then recovered with Algorithm 1's
    ``recovery`` reading (None: the plain policy acts).

    The paper's setting is the default attack, L-inf PGD-40 (``attack="linf_pgd"``) against the plain
    policy. Beyond the paper: another ``attack`` kind (``barrel_lib.method.attacks.ATTACKS``; ``epsilon`` is per
    observation value for every kind), ``restarts`` of the attack, and ``adaptive``: the attack aims at
    the recovered policy itself (PGD through Algorithm 1), so the defender's recovery is what it fools;
    ``source``: a transfer (black-box) attack, crafted on another agent of the same game (a regime name, see
    ``barrel_lib.core.registry.REGIMES``) against that agent's own clean argmax action, and applied unchanged
    to the agent that decides (``decide``'s ``source`` is that agent's policy).
    """

    epsilon: float | None = None
    recovery: str | None = None
    pgd_steps: int = PGD_STEPS
    attack: str = "linf_pgd"
    restarts: int = 1
    adaptive: bool = False
    source: str | None = None

    def __post_init__(self) -> None:
        if self.epsilon is not None:
            self.attacker()  # the attack validates its own fields
        else:
            check_attack(self.attack)  # a clean setting still names no unknown attack
        if self.recovery is not None and self.recovery not in VARIANTS:
            raise ValueError(f"unknown recovery variant {self.recovery!r}; valid: {', '.join(VARIANTS)}")
        if self.adaptive and (self.recovery is None or self.epsilon is None):
            raise ValueError("an adaptive attack aims at the recovered policy: give both epsilon and recovery")
        if self.source is not None:
            if self.epsilon is None:
                raise ValueError(f"a transfer attack from {self.source!r} needs an epsilon to craft its examples at")
            if self.adaptive:
                raise ValueError("an attack is either adaptive (aimed at the recovered policy) or a transfer from "
                                 f"another agent ({self.source!r}), not both")
            if not self.source or not self.source.replace("_", "").replace("-", "").isalnum():
                raise ValueError(f"source {self.source!r} is not an agent's name (a regime such as 'nature_adv')")

    def attacker(self) -> Attack:
        """The attack of an attacked setting."""
        if self.epsilon is None:
            raise ValueError("a clean setting has no attack: give epsilon")
        return Attack(self.attack, self.epsilon, self.pgd_steps, self.restarts)

    @property
    def slug(self) -> str:
        """A file-name label: ``clean``, ``pgd0.05``, ``pgd0.05-mask``, ``clean-mask`` (+ ``-s10`` if not PGD-40;
        ``fgsm0.05``, ``l2pgd0.05``, ``noise0.05``, ``mad0.05`` for other attacks, ``-r3`` restarts, ``-adaptive``,
        ``-from<source>`` for a transfer attack)."""
        s = "clean" if self.epsilon is None else f"{SLUG_PREFIX[self.attack]}{self.epsilon:g}"
        s += f"-{self.recovery}" if self.recovery else ""
        if self.epsilon is not None and self.attack in ITERATIVE and self.pgd_steps != PGD_STEPS:
            s += f"-s{self.pgd_steps}"
        s += f"-r{self.restarts}" if self.restarts > 1 else ""
        s += f"-from{self.source}" if self.source else ""
        return s + ("-adaptive" if self.adaptive else "")


@dataclass
class Outcome:
    """Logits of one batch of states: clean, attacked (if attacked), recovered (if recovering)."""

    clean: torch.Tensor
    attacked: torch.Tensor | None = None
    recovered: torch.Tensor | None = None
    adversarial: torch.Tensor | None = None
    recovered_by: dict[str, torch.Tensor] = field(default_factory=dict)  # every reading asked for
    polarization: torch.Tensor | None = None  # per state, of BAM's attention map on the state acted on

    @property
    def acted(self) -> torch.Tensor:
        """The logits the agent acts on in this setting."""
        return next(t for t in (self.recovered, self.attacked, self.clean) if t is not None)

    def decisions(self, reading: str | None = None) -> Decisions:
        """The per-state actions the defense metrics count. Without an attack the attacked action is the
        clean one; without recovery the recovered action is the attacked one (the plain policy acts).
        ``reading`` picks one of ``recovered_by``."""
        attacked = self.clean if self.attacked is None else self.attacked
        recovered = self.recovered_by[reading] if reading is not None else self.recovered
        return Decisions.from_logits(self.clean, attacked, attacked if recovered is None else recovered)


def decide(policy: ActorCriticPolicy, obs: torch.Tensor, setting: Setting, readings: tuple[str, ...] = (),
           source: ActorCriticPolicy | None = None) -> Outcome:
    """Logits for observations (uint8 or [0, 255] float, (N, 4, 84, 84)) under ``setting``.

    The attack's label is the clean argmax action; recovery acts on the attacked observations (on the clean
    ones when nothing is attacked, which measures what recovery costs). ``readings``: also recover with
    these readings of Algorithm 1 from the same attacked states (``Outcome.recovered_by``), one attack for
    all of them; a BAM policy also reports the polarization of its attention map on those states.
    ``source``: the policy of ``setting.source`` (a transfer attack), on which the examples are crafted, against
    its own clean argmax action; the deciding policy is never queried by the attack.
    """
    if (setting.source is None) != (source is None):
        raise ValueError(f"setting {setting.slug!r} " + (f"crafts its examples on {setting.source!r}: pass that agent's "
                         "policy as source" if source is None else "is no transfer attack: pass no source policy"))
    x = obs.to(policy.device).float() / 255.0
    with torch.no_grad():
        out = Outcome(clean=obs_logits(policy, x))
    seen = x
    if setting.epsilon is not None:
        labels = out.clean.argmax(1)  # the clean argmax action, already computed: no second clean forward
        attacked_net = policy if source is None else source.to(policy.device)
        if source is not None:
            with torch.no_grad():
                labels = obs_logits(source, x).argmax(1)  # the source's own decision, which it crafts against
        target = ((lambda o: recover(policy, o, setting.recovery)) if setting.adaptive
                  else (lambda o: obs_logits(attacked_net, o)))
        out.adversarial = seen = setting.attacker()(target, x, labels, network=attacked_net).adversarial
        with torch.no_grad():
            out.attacked = obs_logits(policy, seen)
    with torch.no_grad():
        for reading in dict.fromkeys(((setting.recovery,) if setting.recovery else ()) + tuple(readings)):
            out.recovered_by[reading] = recover(policy, seen, reading)
        if setting.recovery is not None:
            out.recovered = out.recovered_by[setting.recovery]
        extractor = policy.features_extractor
        if getattr(extractor, "bam", None) is not None and (setting.recovery or readings):
            out.polarization = polarization_per_state(extractor.bam.attention(extractor.conv1_activations(seen)))
    return out
