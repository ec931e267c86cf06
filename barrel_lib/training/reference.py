"""The RL Zoo's PPO agents on our games (``data/reference/rl-zoo-ppo/``): reference learning curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from barrel_lib.training.checkpoints import regime_arch
from barrel_lib.core.paths import REPO_ROOT
from barrel_lib.method.envs import GAMES

ZOO_DIR = REPO_ROOT / "data" / "reference" / "rl-zoo-ppo"


def zoo_curve(game: str) -> pd.DataFrame:
    """The zoo agent's periodic evaluations (mean over its evaluation games, sampled actions) against agent steps."""
    d = np.load(ZOO_DIR / GAMES[game] / "evaluations.npz")
    return pd.DataFrame({"timesteps": d["timesteps"], "score": d["results"].mean(axis=1)})


def zoo_at(game: str, lo: float = 1.9e6, hi: float = 2.1e6) -> float:
    """The zoo agent's mean evaluation score between ``lo`` and ``hi`` steps (around our 2M budget)."""
    z = zoo_curve(game)
    return float(z[(z.timesteps >= lo) & (z.timesteps <= hi)].score.mean())


ZOO_BUDGET = 10_000_000  # the zoo's n_timesteps for Atari PPO (its config.yml): both schedules anneal over their budget
GAP_POINTS = (250_000, 500_000, 1_000_000, 1_500_000, 2_000_000)


def lr_left(t: float, budget: float) -> float:
    """The fraction of its initial learning rate (and clip range) a linear schedule over ``budget`` has at step ``t``."""
    return max(0.0, 1.0 - t / budget)


def gap_over_training(game: str, curve: pd.DataFrame, budget: float, points=GAP_POINTS,
                      half_window: float = 100_000) -> pd.DataFrame:
    """Our training games (``curve``: timesteps, score, games) against the zoo's evaluations around each point.

    Beside each: the learning-rate fraction each schedule has left there. If the gap opens only as our
    schedule anneals faster than the zoo's, the schedule explains it; a gap already there while both
    schedules are near their start points at something else (the env adapter, say).
    """
    z = zoo_curve(game)
    rows = []
    for t in points:
        ours = curve[(curve.timesteps > t - half_window) & (curve.timesteps <= t + half_window)]
        zoo = z[(z.timesteps > t - half_window) & (z.timesteps <= t + half_window)]
        if not len(ours) or not len(zoo):
            continue
        mean = float((ours.score * ours.games).sum() / ours.games.sum())
        rows.append({"steps": t, "ours_training": mean, "zoo_evaluation": float(zoo.score.mean()),
                     "ours_over_zoo": mean / float(zoo.score.mean()),
                     "our_lr_left": lr_left(t, budget), "zoo_lr_left": lr_left(t, ZOO_BUDGET)})
    return pd.DataFrame(rows)


def parity_summary(path, start: float = 0, end: float | None = None) -> pd.DataFrame | None:
    """The learning-parity (or resume-fidelity, precision-parity) benchmark's result, per arm: games, the mean
    of its last 20 games, and of its games in each fifth of the steps from ``start`` to ``end`` (default: the
    last game of any arm); None if the benchmark has not run."""
    path = Path(path)
    return arm_fifths(pd.read_csv(path), start, end) if path.exists() else None


def arm_fifths(df: pd.DataFrame, start: float = 0, end: float | None = None) -> pd.DataFrame:
    """``parity_summary`` of the rows themselves (arm, timesteps, score)."""
    end = df.timesteps.max() if end is None else end
    edges = np.linspace(start, end, 6)
    rows = []
    for arm, g in df.groupby("arm", sort=False):
        row = {"arm": arm, "games": len(g), "last_20_games": float(g.score.tail(20).mean())}
        for lo, hi in zip(edges[:-1], edges[1:]):
            part = g[(g.timesteps > lo) & (g.timesteps <= hi)]
            row[f"to_{int(round(hi / 1000))}k"] = float(part.score.mean()) if len(part) else float("nan")
        rows.append(row)
    return pd.DataFrame(rows)


ARM_LABELS = {"ours": "our adapter as it trains", "ours-no-fire": "our adapter without FIRE after a life loss"}


def parity_finding(game: str, summary: pd.DataFrame, margin: float = 1.2) -> str:
    """The learning-parity verdict of ``parity_summary``'s table, one line per arm of ours: stock over that
    arm in each fifth after the first (the first is mostly random play) and over the last 20 games. Stock
    faster by more than ``margin`` in every such fifth: that adapter costs learning by itself; within
    ``margin`` either way in every fifth: the arms learn alike (one seed per arm either way)."""
    arms = summary.set_index("arm")
    fifths = [c for c in summary.columns if c.startswith("to_")][1:]
    lines = []
    for arm in [a for a in arms.index if a != "stock"]:
        ratios = arms.loc["stock", fifths] / arms.loc[arm, fifths]
        last = arms.loc["stock", "last_20_games"] / arms.loc[arm, "last_20_games"]
        if (ratios > margin).all():
            verdict = "stock learns faster throughout: this adapter costs learning by itself"
        elif ((ratios <= margin) & (ratios >= 1 / margin)).all():
            verdict = "the arms learn alike: the adapter is not what holds ours back"
        else:
            verdict = "mixed: neither arm is ahead in every fifth"
        lines.append(f"- **{game}, stock against {ARM_LABELS.get(arm, arm)} (`{arm}`): {verdict}** (one seed per "
                     "arm). Stock over it per fifth after the first: " + ", ".join(f"{r:.2f}" for r in ratios)
                     + f"; over the last 20 games {last:.2f}.")
    return "\n".join(lines)


HUMAN_RANDOM_CSV = REPO_ROOT / "data" / "reference" / "atari-human-random" / "scores.csv"


def human_normalized(game: str, score) -> np.ndarray:
    """(score - random) / (human - random), with the random and human scores of the DQN Zoo's Atari table."""
    ref = pd.read_csv(HUMAN_RANDOM_CSV).set_index("game")
    if game not in ref.index:
        raise ValueError(f"no random/human score for {game!r} in {HUMAN_RANDOM_CSV}; known: {', '.join(ref.index)}")
    random, human = ref.loc[game, "random"], ref.loc[game, "human"]
    return (np.asarray(score, dtype=float) - random) / (human - random)


def gap_findings(gap: pd.DataFrame, early_lr: float = 0.75, parity_at: float = 0.9) -> list[str]:
    """One line per agent of ``gap_over_training``'s table (with game and regime columns): its ratio to the zoo
    while our schedule still has ``early_lr`` of its learning rate left, against its ratio at the end."""
    lines = []
    for (game, regime), g in gap.groupby(["game", "regime"], sort=False):
        early, last = g[g.our_lr_left >= early_lr], g.iloc[-1]
        if not len(early):
            continue
        ratio = early.ours_over_zoo.mean()
        why = ("already behind before the schedules differ much: something besides the schedule"
               if ratio < parity_at else "level with the zoo early: the gap opens as our schedule anneals")
        if regime_arch(regime)[1]:
            why += (" (in an adversarial regime that includes the attack: every 10th observation batch of its training "
                    "games is a PGD example, so they score below its clean play; compare its clean evaluation above)")
        lines.append(f"- {game} `{regime}`: {ratio:.2f} of the zoo up to {int(early.steps.max()):,} steps (our learning rate "
                     f"at >= {early_lr:.0%}), {last.ours_over_zoo:.2f} at {int(last.steps):,} (ours at "
                     f"{last.our_lr_left:.0%}, the zoo's at {last.zoo_lr_left:.0%}): {why}.")
    return lines
