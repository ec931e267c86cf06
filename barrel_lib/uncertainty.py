"""95% intervals by bootstrap over games.

The states of one game are correlated, so rates over states resample whole games, never states: each
replicate draws as many games as there are, with replacement, and pools the states of the drawn games.
Scores are one number per game, so their bootstrap is the plain one. Every verdict in the book holds for
one training seed; these intervals are over evaluation games only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

N_BOOT = 2000
LEVEL = 0.95


def _interval(replicates: np.ndarray, level: float) -> tuple[float, float]:
    lo, hi = np.nanquantile(replicates, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def mean_ci(scores: ArrayLike, n_boot: int = N_BOOT, level: float = LEVEL, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean score over games."""
    x = np.asarray(scores, dtype=float)
    if len(x) == 0:
        return float("nan"), float("nan")
    idx = np.random.default_rng(seed).integers(0, len(x), (n_boot, len(x)))
    return _interval(x[idx].mean(axis=1), level)


def rate_ci(flags: ArrayLike, games: ArrayLike, n_boot: int = N_BOOT, level: float = LEVEL,
            seed: int = 0) -> tuple[float, float]:
    """Interval of a pooled rate in percent (``flags`` per state), resampling the games the states came from."""
    flags, games = np.asarray(flags, dtype=float), np.asarray(games)
    if len(flags) == 0:
        return float("nan"), float("nan")
    ids = np.unique(games)
    hits = np.array([flags[games == g].sum() for g in ids])
    sizes = np.array([(games == g).sum() for g in ids])
    draw = np.random.default_rng(seed).integers(0, len(ids), (n_boot, len(ids)))
    return _interval(100.0 * hits[draw].sum(axis=1) / sizes[draw].sum(axis=1), level)


def ratio_ci(a: ArrayLike, b: ArrayLike, n_boot: int = N_BOOT, level: float = LEVEL, seed: int = 0) -> tuple[float, float]:
    """Interval of mean(a) / mean(b), the games of each resampled independently."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    rng = np.random.default_rng(seed)
    ma = a[rng.integers(0, len(a), (n_boot, len(a)))].mean(axis=1)
    mb = b[rng.integers(0, len(b), (n_boot, len(b)))].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _interval(np.where(mb > 0, ma / mb, np.nan), level)
