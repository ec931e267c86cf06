"""Env throughput: our envpool adapter with and without FIRE after a life loss, against stock SB3's Atari
stack (``make_atari_env`` + ``VecFrameStack``), 8 training envs, the same random actions, rounds alternating.

python -m benchmarks.env_throughput --game Breakout --steps 3000 --rounds 2
Prints agent steps/s of each arm per round, the best of each, and the ratios against stock. The FIRE adapter
steps each env that lost a life three more times (no-op, FIRE, RIGHT), so its cost grows with how often lives
are lost: random play in Breakout loses one every ~35 agent steps per env, a trained agent far fewer.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from barrel_lib.method.envs import GAMES, fire_after_life_loss, make_vec_env
from barrel_lib.core.precision import cpu_name
from benchmarks.train_throughput import stock_env

N_ENVS = 8


def rate(env, actions: np.ndarray) -> tuple[float, int]:
    """Agent steps/s over ``actions`` (steps x envs) and the episode ends seen."""
    env.reset()
    ends, start = 0, time.perf_counter()
    for a in actions:
        ends += int(env.step(a)[2].sum())
    seconds = time.perf_counter() - start
    env.close()
    return actions.size / seconds, ends


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--game", default="Breakout", choices=list(GAMES))
    parser.add_argument("--steps", type=int, default=3000, help="vector steps per arm and round")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    arms = {"stock SB3": lambda: stock_env(args.game, 0),
            "ours": lambda: make_vec_env(args.game, N_ENVS, seed=0, training=True)}
    if fire_after_life_loss(args.game):
        arms["ours without FIRE"] = lambda: make_vec_env(args.game, N_ENVS, seed=0, training=True, fire=False)
    print(f"machine: {cpu_name()}; {args.game}, {N_ENVS} envs, {args.steps} vector steps per arm and round", flush=True)
    n_actions = int(make_vec_env(args.game, 1).action_space.n)
    best: dict[str, float] = {}
    for r in range(args.rounds):
        actions = np.random.default_rng(r).integers(0, n_actions, (args.steps, N_ENVS))
        for arm, build in arms.items():
            steps_per_s, ends = rate(build(), actions)
            best[arm] = max(best.get(arm, 0.0), steps_per_s)
            print(f"round {r}: {arm:>18}: {steps_per_s:7.0f} agent steps/s ({ends} episode ends)", flush=True)
    for arm, value in best.items():
        print(f"best {arm:>18}: {value:7.0f} agent steps/s, ratio vs stock {value / best['stock SB3']:.2f}")


if __name__ == "__main__":
    main()
