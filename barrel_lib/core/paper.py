"""The paper's reported numbers, read from ``data/paper/`` (transcribed once; see its README)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import pandas as pd

from barrel_lib.core.paths import REPO_ROOT

PAPER_DIR = REPO_ROOT / "data" / "paper"
EPSILONS = (0.01, 0.05, 0.1, 0.5)  # Table 3
TABLE2_EPSILON = 0.05  # "each frame is attacked with an epsilon = 0.05"
REGIME_LABELS = {"nature": "Nature-CNN", "bam": "BAM-CNN", "nature_adv": "Nature-CNN-Adv.", "bam_adv": "BAM-CNN-Adv."}
METRIC_LABELS = {"successful_attacks": "% Successful Attacks", "reversed_top1": "Reversed-TOP-1",
                 "reversed_top2": "Reversed-TOP-2", "reversed_any": "Reversed-ANY"}


@lru_cache(maxsize=None)
def _read(name: str, root: Path = PAPER_DIR) -> pd.DataFrame:
    return pd.read_csv(Path(root) / name)


def table1() -> pd.DataFrame:
    """Table 1: best baseline under attack, BAM-CNN-Adv. + recovery, and their ratio, per game."""
    return _read("table1_summary.csv").copy()


def table2() -> pd.DataFrame:
    """Table 2: mean and std of the raw score per game, regime and env (default / attacked)."""
    return _read("table2_reward.csv").copy()


def table3() -> pd.DataFrame:
    """Table 3: defense metrics in percent per game, metric and epsilon."""
    return _read("table3_defense.csv").copy()


def parameter_totals() -> dict[str, int]:
    """The parameter counts of Sec. 3.1 per architecture."""
    df = _read("parameters.csv")
    return dict(zip(df["architecture"], df["parameters"].astype(int)))
