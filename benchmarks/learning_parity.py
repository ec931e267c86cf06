"""Learning parity: stock SB3 and ours trained with the same seed on MsPacman; prints both final mean scores.

python -m benchmarks.learning_parity --steps 300000
The final score is the mean raw score of the last 20 whole games of training (from info["episode"]).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.train_throughput import stock_model
from barrel_lib.training import make_ppo, make_train_env


class Scores(BaseCallback):
    """Collects the raw score of every finished game."""

    def __init__(self) -> None:
        super().__init__()
        self.scores: list[float] = []

    def _on_step(self) -> bool:
        self.scores += [i["episode"]["r"] for i in self.locals["infos"] if "episode" in i]
        return True


def final_score(model: PPO, steps: int) -> tuple[float, float]:
    """Train ``model`` for ``steps``; return the mean score of its last 20 games and its wall-clock steps/s."""
    scores = Scores()
    start = time.perf_counter()
    model.learn(steps, callback=scores)
    return float(np.mean(scores.scores[-20:])), steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--game", default="MsPacman")
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(2)
    stock, rate = final_score(stock_model(args.game, args.seed), args.steps)
    print(f"stock final mean score: {stock:.1f} ({rate:.0f} steps/s)", flush=True)
    ours, rate = final_score(make_ppo(make_train_env(args.game, args.seed, False), "nature", args.seed, device="cpu"), args.steps)
    print(f"ours final mean score: {ours:.1f} ({rate:.0f} steps/s)")


if __name__ == "__main__":
    main()
