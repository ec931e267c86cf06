"""The paper's defense metrics: % successful attacks and Reversed-TOP-1 / TOP-2 / ANY."""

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


def _percent(flags: np.ndarray, over: np.ndarray) -> float:
    """Percentage of ``flags`` among the states selected by ``over``; NaN when none is selected."""
    n = int(over.sum())
    return float(100.0 * flags[over].sum() / n) if n else float("nan")


def defense_metrics(d: Decisions) -> dict[str, float]:
    """All rates in percent: reversed ones over successfully attacked states (paper) and over all states."""
    hit = successful(d)
    every = np.ones_like(hit, dtype=bool)
    rates = {"n_states": float(len(hit)), "successful_attacks": _percent(hit, every)}
    for name, fn in (("reversed_top1", reversed_top1), ("reversed_top2", reversed_top2), ("reversed_any", reversed_any)):
        flags = fn(d)
        rates[name] = _percent(flags, hit)
        rates[f"{name}_all_states"] = _percent(flags, every)
    return rates
