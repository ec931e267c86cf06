"""Command line: ``python -m barrel_lib.train --game MsPacman --arch bam --adv [--resume]``."""

from __future__ import annotations

import argparse
from pathlib import Path

from barrel_lib.checkpoints import MODELS_DIR, regime_name
from barrel_lib.envs import GAMES
from barrel_lib.models import ARCHITECTURES
from barrel_lib.training import ADV_EPSILON, ADV_PERIOD, ADV_STEPS, PARKED_DIR, RUNS_DIR, TRAINING_DIR, park, train


def main(argv: list[str] | None = None) -> None:
    """Parse arguments and train one of the paper's regimes."""
    parser = argparse.ArgumentParser(description="Train one BARReL regime with PPO.")
    parser.add_argument("--game", required=True, choices=list(GAMES))
    parser.add_argument("--arch", required=True, choices=list(ARCHITECTURES))
    parser.add_argument("--adv", action="store_true", help="adversarial training (PGD every --adv-period steps)")
    parser.add_argument("--timesteps", type=int, default=2_000_000, help="total agent steps (all 8 envs)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resume", action="store_true",
                        help="continue runs/<Game>/<regime>/latest.zip, or the parked copy under --parked-dir")
    parser.add_argument("--park", action="store_true",
                        help="only copy the run's resume point to --parked-dir (to commit it) and exit")
    parser.add_argument("--device", default="auto", help="auto (CUDA if present), cpu or cuda")
    parser.add_argument("--save-every", type=int, default=50_000, help="steps between resumable checkpoints")
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--adv-period", type=int, default=ADV_PERIOD)
    parser.add_argument("--adv-epsilon", type=float, default=ADV_EPSILON)
    parser.add_argument("--adv-steps", type=int, default=ADV_STEPS, help="PGD iterations")
    parser.add_argument("--runs-dir", type=Path, default=RUNS_DIR, help="where runs/<Game>/<regime>/ live")
    parser.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="where the checkpoint is exported")
    parser.add_argument("--training-dir", type=Path, default=TRAINING_DIR, help="where the learning curve goes")
    parser.add_argument("--parked-dir", type=Path, default=PARKED_DIR, help="where parked partial runs live")
    a = parser.parse_args(argv)
    if a.park:
        regime = regime_name(a.arch, a.adv)
        out = park(a.runs_dir / a.game / regime, a.parked_dir / a.game / regime)
    else:
        out = train(a.game, a.arch, a.adv, a.timesteps, a.seed, a.resume, a.device, a.save_every, a.eval_episodes,
                    a.runs_dir, a.models_dir, a.training_dir, a.parked_dir, a.adv_period, a.adv_epsilon, a.adv_steps)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
