"""The RL Zoo's PPO agents on our games (``data/reference/rl-zoo-ppo/``): reference learning curves."""

from __future__ import annotations

import numpy as np
import pandas as pd

from barrel_lib.checkpoints import REPO_ROOT
from barrel_lib.envs import GAMES

ZOO_DIR = REPO_ROOT / "data" / "reference" / "rl-zoo-ppo"


def zoo_curve(game: str) -> pd.DataFrame:
    """The zoo agent's periodic evaluations (mean over its evaluation games, sampled actions) against agent steps."""
    d = np.load(ZOO_DIR / GAMES[game] / "evaluations.npz")
    return pd.DataFrame({"timesteps": d["timesteps"], "score": d["results"].mean(axis=1)})


def zoo_at(game: str, lo: float = 1.9e6, hi: float = 2.1e6) -> float:
    """The zoo agent's mean evaluation score between ``lo`` and ``hi`` steps (around our 2M budget)."""
    z = zoo_curve(game)
    return float(z[(z.timesteps >= lo) & (z.timesteps <= hi)].score.mean())
