"""95% intervals by bootstrap over games.

The states of one game are correlated, so rates over states resample whole games, never states: each
replicate draws as many games as there are, with replacement, and pools the states of the drawn games.
Scores are one number per game, so their bootstrap is the plain one. These intervals are over evaluation
games of one training seed; ``seeds_ci`` covers several seeds of one cell (seeds, and games within each).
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
    if len(np.asarray(flags)) == 0:
        return float("nan"), float("nan")
    return _interval(_rate_replicates(flags, games, n_boot, np.random.default_rng(seed)), level)


def _rate_replicates(flags: ArrayLike, games: ArrayLike, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """``n_boot`` replicates of a pooled rate in percent, each pooling the states of as many games, drawn with
    replacement, as there are."""
    flags, games = np.asarray(flags, dtype=float), np.asarray(games)
    ids = np.unique(games)
    hits = np.array([flags[games == g].sum() for g in ids])
    sizes = np.array([(games == g).sum() for g in ids])
    draw = rng.integers(0, len(ids), (n_boot, len(ids)))
    return 100.0 * hits[draw].sum(axis=1) / sizes[draw].sum(axis=1)


def seeds_rate_ci(per_seed: list[tuple[ArrayLike, ArrayLike]], n_boot: int = N_BOOT, level: float = LEVEL,
                  seed: int = 0) -> tuple[float, float]:
    """Interval of the mean over training seeds of each seed's pooled rate in percent (per seed: ``flags`` per
    state and the games the states came from), covering seeds and games: seeds drawn with replacement, the games
    of each drawn seed resampled within it as ``rate_ci`` resamples them (each seed's states are its own agent's)."""
    if not per_seed or any(len(np.asarray(f)) == 0 for f, _ in per_seed):
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    return _interval(_pick_seeds(np.stack([_rate_replicates(f, g, n_boot, rng) for f, g in per_seed], axis=1), rng), level)


def seeds_games_ci(per_seed: list[tuple[ArrayLike, ArrayLike]], statistic=np.mean, n_boot: int = N_BOOT, level: float = LEVEL,
                   seed: int = 0) -> tuple[float, float]:
    """Interval of the mean over training seeds of each seed's ``statistic`` of per-state values (per seed: the
    values and the games the states came from), covering seeds and games: seeds drawn with replacement, the games of
    each drawn seed resampled within it as ``games_ci`` resamples them."""
    if not per_seed or any(len(np.asarray(v)) == 0 for v, _ in per_seed):
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    return _interval(_pick_seeds(np.stack([_game_replicates(v, g, statistic, n_boot, rng) for v, g in per_seed], axis=1), rng),
                     level)


def _pick_seeds(per_seed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Replicates of the mean over seeds from replicates of each seed's statistic (``(n_boot, seeds)``): each
    replicate draws as many seeds as there are, with replacement, and averages their replicates."""
    picks = rng.integers(0, per_seed.shape[1], per_seed.shape)
    return np.take_along_axis(per_seed, picks, axis=1).mean(axis=1)


def ratio_ci(a: ArrayLike, b: ArrayLike, n_boot: int = N_BOOT, level: float = LEVEL, seed: int = 0) -> tuple[float, float]:
    """Interval of mean(a) / mean(b), the games of each resampled independently."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    rng = np.random.default_rng(seed)
    ma = a[rng.integers(0, len(a), (n_boot, len(a)))].mean(axis=1)
    mb = b[rng.integers(0, len(b), (n_boot, len(b)))].mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _interval(np.where(mb > 0, ma / mb, np.nan), level)


def iqm(scores: ArrayLike) -> float:
    """Interquartile mean (rliable's ``aggregate_iqm``): the mean of the middle 50% of all scores pooled."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.concatenate([np.ravel(s) for s in scores]), 0.25))


def pooled_mean(scores: ArrayLike) -> float:
    """Mean over tasks of each task's mean score (rliable's ``aggregate_mean`` for equal runs per task)."""
    return float(np.mean([np.mean(s) for s in scores]))


def stratified_ci(tasks: list[ArrayLike], aggregate, n_boot: int = N_BOOT, level: float = LEVEL,
                  seed: int = 0) -> tuple[float, float]:
    """rliable's stratified bootstrap interval (Agarwal et al. 2021, ``StratifiedBootstrap``, percentile):
    each replicate resamples the runs of every task with replacement, within that task, and aggregates
    the resampled tasks together. Here a task is a game and a run is one evaluation game of it (one
    training seed: the interval is over evaluation games only, as everywhere in the book)."""
    tasks = [np.asarray(t, dtype=float) for t in tasks]
    if not tasks or any(len(t) == 0 for t in tasks):
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    draws = [rng.integers(0, len(t), (n_boot, len(t))) for t in tasks]
    reps = np.array([aggregate([t[d[b]] for t, d in zip(tasks, draws)]) for b in range(n_boot)])
    return _interval(reps, level)


def diff_ci(a: ArrayLike, b: ArrayLike, n_boot: int = N_BOOT, level: float = LEVEL, seed: int = 0) -> tuple[float, float]:
    """Interval of mean(a) - mean(b), the games of each resampled independently (two agents' games are not
    pairs: the same env seeds, but each agent's actions take its games elsewhere)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(a) == 0 or len(b) == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    ma = a[rng.integers(0, len(a), (n_boot, len(a)))].mean(axis=1)
    mb = b[rng.integers(0, len(b), (n_boot, len(b)))].mean(axis=1)
    return _interval(ma - mb, level)


def _game_replicates(values: ArrayLike, games: ArrayLike, statistic, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """``statistic`` of ``n_boot`` replicates of per-state ``values``, each pooling the states of as many games,
    drawn with replacement, as there are."""
    values, games = np.asarray(values, dtype=float), np.asarray(games)
    ids = np.unique(games)
    parts = [values[games == g] for g in ids]
    draw = rng.integers(0, len(ids), (n_boot, len(ids)))
    return np.array([statistic(np.concatenate([parts[i] for i in d])) for d in draw])


def games_ci(values: ArrayLike, games: ArrayLike, statistic=np.mean, n_boot: int = N_BOOT, level: float = LEVEL,
             seed: int = 0) -> tuple[float, float]:
    """Interval of ``statistic`` of per-state ``values``, resampling the games the states came from (as
    ``rate_ci``): each replicate pools the states of as many games, drawn with replacement, as there are."""
    if len(np.asarray(values)) == 0:
        return float("nan"), float("nan")
    return _interval(_game_replicates(values, games, statistic, n_boot, np.random.default_rng(seed)), level)


def games_diff_ci(a: ArrayLike, games_a: ArrayLike, b: ArrayLike, games_b: ArrayLike, statistic=np.mean,
                  n_boot: int = N_BOOT, level: float = LEVEL, seed: int = 0) -> tuple[float, float]:
    """Interval of ``statistic(a) - statistic(b)`` for per-state (or per-game) values of two agents, the games of
    each resampled independently as ``games_ci`` resamples them (two agents' games are not pairs)."""
    if len(np.asarray(a)) == 0 or len(np.asarray(b)) == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    return _interval(_game_replicates(a, games_a, statistic, n_boot, rng) - _game_replicates(b, games_b, statistic, n_boot, rng),
                     level)


def seeds_ci(per_seed: list[ArrayLike], n_boot: int = N_BOOT, level: float = LEVEL, seed: int = 0) -> tuple[float, float]:
    """Interval of the mean over training seeds of each seed's mean score, covering seeds and games: each
    replicate draws as many seeds as there are, with replacement, and resamples the games of each drawn seed
    within it (the two-level bootstrap of runs and their episodes). Few seeds make a coarse interval: three
    seeds have ten distinct draws."""
    runs = [np.asarray(s, dtype=float) for s in per_seed]
    if not runs or any(len(r) == 0 for r in runs):
        return float("nan"), float("nan")
    return _interval(_seed_replicates(runs, n_boot, np.random.default_rng(seed)), level)


def _seed_replicates(runs: list[np.ndarray], n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """``n_boot`` replicates of the mean over seeds of each seed's mean: seeds drawn with replacement, the games of
    each drawn seed resampled within it."""
    return _pick_seeds(np.stack([r[rng.integers(0, len(r), (n_boot, len(r)))].mean(axis=1) for r in runs], axis=1), rng)


def seed_spread(per_seed: list[ArrayLike]) -> dict[str, float]:
    """How much the score varies between training seeds beside how much it varies between games of one seed:
    the standard deviation of the seeds' means, and the mean over seeds of the standard deviation of its games."""
    runs = [np.asarray(s, dtype=float) for s in per_seed]
    means = np.array([r.mean() for r in runs])
    return {"between_seeds_sd": float(means.std(ddof=1)) if len(runs) > 1 else float("nan"),
            "between_games_sd": float(np.mean([r.std(ddof=1) for r in runs if len(r) > 1])) if any(len(r) > 1 for r in runs)
            else float("nan")}


class Runs:
    """One agent's scores over several training seeds (one array of game scores per seed), where a claim's
    quantity is the mean over seeds of each seed's mean: ``mean`` is that, ``len`` the games of its smallest seed
    (what ``games_needed`` scales). ``diff_interval`` takes it wherever it takes one seed's array."""

    def __init__(self, per_seed: list[ArrayLike]) -> None:
        self.per_seed = [np.asarray(s, dtype=float) for s in per_seed]
        if len(self.per_seed) < 1 or any(len(s) == 0 for s in self.per_seed):
            raise ValueError("Runs needs at least one seed, each with at least one game")

    def mean(self) -> float:
        return float(np.mean([s.mean() for s in self.per_seed]))

    def __len__(self) -> int:
        return min(len(s) for s in self.per_seed)

    def __repr__(self) -> str:
        return f"Runs({len(self.per_seed)} seeds, mean {self.mean():.3g})"


def seeds_diff_ci(a: list[ArrayLike], b: list[ArrayLike], n_boot: int = N_BOOT, level: float = LEVEL,
                  seed: int = 0) -> tuple[float, float]:
    """Interval of (mean over seeds of ``a``) - (mean over seeds of ``b``), each side resampled as ``seeds_ci``
    resamples it (seeds, then games within each), the two apart."""
    ra, rb = ([np.asarray(r, dtype=float) for r in side] for side in (a, b))
    if not ra or not rb or any(len(r) == 0 for r in ra + rb):
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    return _interval(_seed_replicates(ra, n_boot, rng) - _seed_replicates(rb, n_boot, rng), level)


def seeds_ratio_ci(a: list[ArrayLike], b: list[ArrayLike], n_boot: int = N_BOOT, level: float = LEVEL,
                   seed: int = 0) -> tuple[float, float]:
    """Interval of (mean over seeds of ``a``) / (mean over seeds of ``b``), each side resampled as ``seeds_ci``
    resamples it, the two apart (the sides may have different seeds: a baseline trained once beside an agent
    trained three times)."""
    ra, rb = ([np.asarray(r, dtype=float) for r in side] for side in (a, b))
    if not ra or not rb or any(len(r) == 0 for r in ra + rb):
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    ma, mb = _seed_replicates(ra, n_boot, rng), _seed_replicates(rb, n_boot, rng)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _interval(np.where(mb > 0, ma / mb, np.nan), level)


def _per_seed(x) -> list[np.ndarray]:
    return x.per_seed if isinstance(x, Runs) else [np.asarray(x, dtype=float)]


def mean_of(x) -> float:
    """The claim's mean of one side: the mean over seeds of each seed's mean (``Runs``), or the mean of one seed's
    games."""
    return x.mean() if isinstance(x, Runs) else float(np.mean(np.asarray(x, dtype=float)))


def ratio_interval(a, b, **kw) -> tuple[float, float]:
    """``ratio_ci`` of two agents' scores, or ``seeds_ratio_ci`` where either side is ``Runs`` (several seeds)."""
    if isinstance(a, Runs) or isinstance(b, Runs):
        return seeds_ratio_ci(_per_seed(a), _per_seed(b), **kw)
    return ratio_ci(a, b, **kw)


def diff_interval(a, b, **kw) -> tuple[float, float]:
    """``diff_ci`` of two agents' scores, or ``seeds_diff_ci`` where either side is ``Runs`` (several seeds)."""
    if isinstance(a, Runs) or isinstance(b, Runs):
        return seeds_diff_ci(_per_seed(a), _per_seed(b), **kw)
    return diff_ci(a, b, **kw)
