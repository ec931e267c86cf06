"""Learning parity: stock SB3 and ours trained with the same seed and schedules; prints both final mean scores.

python -m benchmarks.learning_parity --game Breakout --steps 300000
The final score is the mean raw score of the last 20 whole games of training (from info["episode"]). Both
arms anneal learning rate and clip range to zero over ``--steps``. Stock SB3's Atari wrappers press FIRE
after a life loss for the agent (FireResetEnv under EpisodicLifeEnv); ours does not, so on Breakout the
difference between the arms bounds what the missing FIRE costs. Every game's score goes to
``data/results/learning_parity_<game>.csv`` (arm, timesteps, score) with its provenance beside it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.train_throughput import stock_model
from barrel_lib.precision import cpu_name
from barrel_lib.results import RESULTS_DIR, write_table
from barrel_lib.training import make_ppo, make_train_env


class Scores(BaseCallback):
    """Collects the raw score of every finished game."""

    def __init__(self) -> None:
        super().__init__()
        self.scores: list[float] = []
        self.timesteps: list[int] = []

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                self.scores.append(info["episode"]["r"])
                self.timesteps.append(self.num_timesteps)
        return True


def train_scores(model: PPO, steps: int, reset_num_timesteps: bool = True) -> tuple[Scores, float]:
    """Train ``model`` for ``steps``; return every finished game's score and the wall-clock steps/s."""
    scores = Scores()
    start = time.perf_counter()
    model.learn(steps, callback=scores, reset_num_timesteps=reset_num_timesteps)
    return scores, steps / (time.perf_counter() - start)


def arms_parser(doc: str, steps: int) -> argparse.ArgumentParser:
    """The options every benchmark that trains arms side by side takes (game, steps per arm, seed, results)."""
    parser = argparse.ArgumentParser(description=doc)
    parser.add_argument("--game", default="MsPacman")
    parser.add_argument("--steps", type=int, default=steps, help="agent steps per arm")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--results-dir", default=str(RESULTS_DIR))
    return parser


def main() -> None:
    args = arms_parser(__doc__, 300_000).parse_args()
    torch.set_num_threads(2)
    print(f"machine: {cpu_name()}; {args.game}, {args.steps} steps per arm, seed {args.seed}", flush=True)
    arms = {"stock": lambda: stock_model(args.game, args.seed),
            "ours": lambda: make_ppo(make_train_env(args.game, args.seed, False), "nature", args.seed, device="cpu")}
    rows, rates = [], {}
    for arm, build in arms.items():
        scores, rates[arm] = train_scores(build(), args.steps)
        rows += [dict(arm=arm, timesteps=t, score=r) for t, r in zip(scores.timesteps, scores.scores)]
        print(f"{arm} final mean score: {np.mean(scores.scores[-20:]):.1f} "
              f"({len(scores.scores)} games, {rates[arm]:.0f} steps/s)", flush=True)
    out = write_table(pd.DataFrame(rows), f"learning_parity_{args.game}",
                      dict(game=args.game, steps=args.steps, seed=args.seed, steps_per_s=rates), {},
                      results_dir=args.results_dir)
    print(f"written: {out}")


if __name__ == "__main__":
    main()
