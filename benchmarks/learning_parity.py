"""Learning parity: stock SB3 and ours trained with the same seed and schedules; prints both final mean scores.

python -m benchmarks.learning_parity --game Breakout --steps 300000 [--arms ours]
The final score is the mean raw score of the last 20 whole games of training (from info["episode"]). All
arms anneal learning rate and clip range to zero over ``--steps``. Stock SB3's Atari wrappers press FIRE
after a life loss for the agent (FireResetEnv under EpisodicLifeEnv); ``ours`` is our env adapter as it
trains (pressing FIRE after a life loss in the games that wait for it, ``envs.FIRE_STALLED``), and in those
games ``ours-no-fire`` is the adapter without that (as before 2026-12-15), so the arms tell what the FIRE
costs. Every game's score goes to ``data/results/learning_parity_<game>.csv`` (arm, timesteps, score) with
its provenance beside it; ``--arms`` reruns some arms and keeps the others' rows when they were run with
the same game, steps and seed (each arm's date, commit and CPU are in the provenance's ``runs``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.train_throughput import stock_model
from barrel_lib.method.envs import fire_after_life_loss
from barrel_lib.core.precision import cpu_name
from barrel_lib.analysis.results import RESULTS_DIR, git_commit, write_table
from barrel_lib.training.ppo import make_ppo, make_train_env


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


def parity_arms(game: str, seed: int) -> dict:
    """The arms of the benchmark for a game: name -> a function building its untrained model."""
    ours = lambda fire: lambda: make_ppo(make_train_env(game, seed, False, fire=fire), "nature", seed, device="cpu")
    arms = {"stock": lambda: stock_model(game, seed), "ours": ours(None)}
    if fire_after_life_loss(game):
        arms["ours-no-fire"] = ours(False)
    return arms


def kept_rows(path: Path, parameters: dict, rerun: list[str]) -> tuple[pd.DataFrame, dict]:
    """Rows and run records of the arms not rerun, from an earlier result with the same ``parameters`` (game,
    steps, seed, and whatever else the benchmark names)."""
    meta = path.with_suffix(".json")
    if not path.exists() or not meta.exists():
        return pd.DataFrame(columns=["arm", "timesteps", "score"]), {}
    old = json.loads(meta.read_text())["parameters"]
    if any(old.get(k) != v for k, v in parameters.items()):
        return pd.DataFrame(columns=["arm", "timesteps", "score"]), {}
    df = pd.read_csv(path)
    return df[~df.arm.isin(rerun)], {a: r for a, r in old.get("runs", {}).items() if a not in rerun}


def run_arms(arms: dict, run: list[str], name: str, parameters: dict, results_dir: str | Path,
             extra: dict | None = None) -> tuple[Path, dict[str, PPO]]:
    """Train the arms ``run`` of ``arms`` (name -> a function building its untrained model) ``parameters["steps"]``
    each, one after the other; write every game's score to ``<name>.csv`` (keeping the rows of arms not rerun
    from an earlier result with the same parameters) with the provenance, each arm's run record and ``extra``
    (a function of the trained models) beside it. Returns the table's path and the trained models."""
    unknown = sorted(set(run) - set(arms))
    if unknown:
        raise SystemExit(f"unknown arms {unknown}; valid: {', '.join(arms)}")
    kept, runs = kept_rows(Path(results_dir) / f"{name}.csv", parameters, run)
    rows, models = [], {}
    for arm in run:
        models[arm] = arms[arm]()
        scores, rate = train_scores(models[arm], parameters["steps"])
        rows += [dict(arm=arm, timesteps=t, score=r) for t, r in zip(scores.timesteps, scores.scores)]
        runs[arm] = {"steps_per_s": round(rate, 1), "cpu": cpu_name(), "commit": git_commit(),
                     "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        print(f"{arm} final mean score: {np.mean(scores.scores[-20:]):.1f} "
              f"({len(scores.scores)} games, {rate:.0f} steps/s)", flush=True)
    df = pd.concat([kept, pd.DataFrame(rows)], ignore_index=True)
    df = df.sort_values("arm", key=lambda a: a.map({k: i for i, k in enumerate(arms)}), kind="stable")
    out = write_table(df, name, {**parameters, "runs": runs, **(extra(models, df) if extra else {})}, {},
                      results_dir=results_dir)
    print(f"written: {out}")
    return out, models


def main() -> None:
    parser = arms_parser(__doc__, 300_000)
    parser.add_argument("--arms", nargs="+", help="arms to run (default: all of the game's); the others' rows are kept")
    args = parser.parse_args()
    arms = parity_arms(args.game, args.seed)
    run = args.arms or list(arms)
    torch.set_num_threads(2)
    print(f"machine: {cpu_name()}; {args.game}, {args.steps} steps per arm, seed {args.seed}, arms {run}", flush=True)
    run_arms(arms, run, f"learning_parity_{args.game}", dict(game=args.game, steps=args.steps, seed=args.seed),
             args.results_dir)


if __name__ == "__main__":
    main()
