"""One trained policy played in both env backends: envpool (training's) and SB3's gymnasium stack.

python -m benchmarks.backend_parity --game MsPacman --regime bam_adv --episodes 10
python -m benchmarks.backend_parity --game MsPacman --zip runs/MsPacman/bam_adv/latest.zip   # a run in progress

Prints the mean and std of the raw score over whole games (actions sampled from the policy, as in the
sidecar's evaluation; ``--deterministic`` for argmax) for each backend and the
difference of the means in standard errors (Welch); within about 2 the backends score alike.
"""

from __future__ import annotations

import argparse

from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy

from barrel_lib.training.checkpoints import load_model
from barrel_lib.method.envs import BACKENDS
from barrel_lib.method.evaluation import Games, evaluate, standard_errors_apart


def policy_from(game: str, regime: str, zip_path: str | None) -> ActorCriticPolicy:
    """The shipped policy of a game and regime, or the policy inside an SB3 ``.zip`` if one is named."""
    if zip_path:
        return PPO.load(zip_path, device="cpu").policy.eval()
    return load_model(game, regime)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--game", default="MsPacman")
    parser.add_argument("--regime", default="bam_adv")
    parser.add_argument("--zip", help="an SB3 model .zip (e.g. a run's latest.zip) instead of the shipped checkpoint")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--deterministic", action="store_true", help="argmax actions instead of sampled ones")
    args = parser.parse_args()
    policy = policy_from(args.game, args.regime, args.zip)
    scores = {}
    for backend in BACKENDS:
        r = evaluate(policy, Games(args.game, args.episodes, args.seed, backend=backend), deterministic=args.deterministic)
        print(f"{backend:>9}: mean {r['mean']:7.1f}  std {r['std']:6.1f}  {r['actions']} actions  {r['scores']}", flush=True)
        scores[backend] = r["scores"]
    print(f"difference of means: {standard_errors_apart(*scores.values()):.2f} standard errors")


if __name__ == "__main__":
    main()
