"""The paper's defense metrics: % successful attacks and Reversed-TOP-1 / TOP-2 / ANY; attention polarization.

Denominators: the Reversed-* rates are over all attacked states (``reversed_top1`` etc.), as the paper's
own numbers require: Breakout at eps 0.5 has 84.54% successful attacks and Reversed-TOP-1 = Reversed-ANY
= 15.45, which is 100 - 84.54, what recovery that never changes an action scores over all states; and
over all states Reversed-ANY >= 100 - successful by definition (a failed attack leaves the clean action),
which all twelve of the paper's columns meet. The rates over successfully attacked states only are kept
beside them (``reversed_top1_of_successful`` etc.).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Decisions:
    """Per state: clean action a*, attacked action a_A, recovered action a_R, clean top-2 actions."""

    clean: np.ndarray
    attacked: np.ndarray
    recovered: np.ndarray
    clean_top2: np.ndarray

    @classmethod
    def from_logits(cls, clean: torch.Tensor, attacked: torch.Tensor, recovered: torch.Tensor) -> "Decisions":
        """Decisions from the three logits tensors (N, n_actions)."""
        return cls(
            clean=clean.argmax(1).cpu().numpy(),
            attacked=attacked.argmax(1).cpu().numpy(),
            recovered=recovered.argmax(1).cpu().numpy(),
            clean_top2=clean.topk(2, dim=1).indices.cpu().numpy(),
        )

    @classmethod
    def concat(cls, parts: list["Decisions"]) -> "Decisions":
        """Decisions of several batches as one."""
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("clean", "attacked", "recovered", "clean_top2")))


def successful(d: Decisions) -> np.ndarray:
    """Per state: the attack switched the argmax action (a_A != a*)."""
    return d.attacked != d.clean


def reversed_top1(d: Decisions) -> np.ndarray:
    """Per state: recovery restored the clean action (a_R == a*)."""
    return d.recovered == d.clean


def reversed_top2(d: Decisions) -> np.ndarray:
    """Per state: the recovered action is one of the clean top-2 actions."""
    return (d.clean_top2 == d.recovered[:, None]).any(axis=1)


def reversed_any(d: Decisions) -> np.ndarray:
    """Per state: the recovered action differs from the attacked one, or is already the clean one."""
    return (d.recovered != d.attacked) | (d.recovered == d.clean)


def recovery_gain(d: Decisions) -> np.ndarray:
    """Per state: +1 where recovery restored a clean action the attack switched, -1 where it lost one the attack
    left, else 0 (a_R == a* minus a_A == a*): its mean is Reversed-TOP-1 minus what it is without recovery."""
    return reversed_top1(d).astype(float) - (~successful(d)).astype(float)


def _percent(flags: np.ndarray, over: np.ndarray) -> float:
    """Percentage of ``flags`` among the states selected by ``over``; NaN when none is selected."""
    n = int(over.sum())
    return float(100.0 * flags[over].sum() / n) if n else float("nan")


METRICS = {"successful_attacks": successful, "reversed_top1": reversed_top1, "reversed_top2": reversed_top2,
           "reversed_any": reversed_any}


def defense_metrics(d: Decisions) -> dict[str, float]:
    """All rates in percent over all attacked states (the paper's reading), and the reversed ones over
    the successfully attacked states only (``<name>_of_successful``)."""
    hit = successful(d)
    every = np.ones_like(hit, dtype=bool)
    rates = {"n_states": float(len(hit))}
    for name, fn in METRICS.items():
        flags = fn(d)
        rates[name] = _percent(flags, every)
        if name != "successful_attacks":
            rates[f"{name}_of_successful"] = _percent(flags, hit)
    return rates


def polarization(m: torch.Tensor | np.ndarray) -> float:
    """How polarized attention values in [0, 1] are: the mean of |2M - 1|.

    1 when every value is 0 or 1 (a binary mask), 0 when every value is 0.5. The paper calls its maps
    "highly polarized (i.e., very high contrast between high- and low-attention areas)"; this is the one
    measure every page of the book uses for that claim.
    """
    m = torch.as_tensor(m, dtype=torch.float64)
    return float((2 * m - 1).abs().mean())


def polarization_per_state(m: torch.Tensor) -> torch.Tensor:
    """``polarization`` of each state's attention map in a batch (N, ...): the mean of |2M - 1| per state."""
    return (2 * m.detach().double() - 1).abs().flatten(1).mean(1)
