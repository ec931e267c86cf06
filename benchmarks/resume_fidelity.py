"""What a faithful resume needs: a run resumed from a full park (weights + Adam state, ~21 MB) and from a
compact one (weights only, ~7 MB: fresh Adam moments) against the same run uninterrupted.

python -m benchmarks.resume_fidelity --game MsPacman --arch nature --warm 100000 --steps 200000
Trains ``--warm`` steps, saves, then three arms of ``--steps`` more each on the same schedule (annealed over
warm + steps): uninterrupted (the same model object goes on), full (``PPO.load`` of the zip, as ``train``
resumes) and weights-only (a fresh PPO with the policy's weights, Adam starting from zero). Full against
uninterrupted is the divergence any resume has (the envs restart, the random streams differ); the question
is whether weights-only diverges more. Per arm: the mean raw score of its training games in each fifth,
of its last 20 games, and the mean KL of its final policy from the uninterrupted one's on 512 states.
Every game's score goes to ``data/results/resume_fidelity_<game>.csv`` with its provenance. Pause the
training queue first (README, "Sharing the two cores").
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.learning_parity import arms_parser, train_scores
from barrel_lib.method.models import obs_logits
from barrel_lib.core.precision import cpu_name
from barrel_lib.training.reference import parity_summary
from barrel_lib.analysis.results import write_table
from barrel_lib.training.ppo import make_ppo, make_train_env


class StopAt(BaseCallback):
    """Ends ``learn`` once the model has ``steps`` steps, so a run of ``total`` steps can be cut where a park is."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _on_step(self) -> bool:
        return self.num_timesteps < self.steps


def probe_states(game: str, n: int, seed: int) -> torch.Tensor:
    """``n`` observations of random play, in [0, 1]: the states the arms' policies are compared on."""
    env = make_train_env(game, seed + 1, False)
    obs, seen = env.reset(), []
    rng = np.random.default_rng(seed)
    while sum(len(o) for o in seen) < n:
        obs, *_ = env.step(rng.integers(0, env.action_space.n, env.num_envs))
        seen.append(obs.copy())
    env.close()
    return torch.as_tensor(np.concatenate(seen)[:n]).float() / 255.0


def kl_from(reference: PPO, other: PPO, states: torch.Tensor) -> float:
    """Mean KL(reference || other) of the action distributions over ``states``."""
    with torch.no_grad():
        p = torch.log_softmax(obs_logits(reference.policy, states), 1)
        q = torch.log_softmax(obs_logits(other.policy, states), 1)
    return float((p.exp() * (p - q)).sum(1).mean())


def main() -> None:
    parser = arms_parser(__doc__, 200_000)
    parser.add_argument("--arch", default="nature", choices=["nature", "bam"])
    parser.add_argument("--warm", type=int, default=100_000, help="agent steps before the cut")
    args = parser.parse_args()
    torch.set_num_threads(2)
    print(f"machine: {cpu_name()}; {args.game} {args.arch}, warm {args.warm} + {args.steps} steps per arm", flush=True)
    total = args.warm + args.steps
    first = make_ppo(make_train_env(args.game, args.seed, False), args.arch, args.seed, device="cpu")
    first.learn(total, callback=StopAt(args.warm))  # cut a run of `total` steps at `warm`, on its schedule
    with tempfile.TemporaryDirectory() as tmp:
        zip_path = Path(tmp) / "latest.zip"
        first.save(zip_path)
        weights = {k: v.clone() for k, v in first.policy.state_dict().items()}
        full = PPO.load(zip_path, env=make_train_env(args.game, args.seed, False), device="cpu")
    compact = make_ppo(make_train_env(args.game, args.seed, False), args.arch, args.seed, device="cpu")
    compact.policy.load_state_dict(weights)
    compact.num_timesteps = first.num_timesteps
    arms = {"uninterrupted": first, "full": full, "weights-only": compact}
    rows, rates = [], {}
    for arm, model in arms.items():
        # every arm goes on to `total` on the schedule of one run of `total` steps, as train() resumes
        scores, rates[arm] = train_scores(model, total - model.num_timesteps, reset_num_timesteps=False)
        rows += [dict(arm=arm, timesteps=t, score=r) for t, r in zip(scores.timesteps, scores.scores)]
    states = probe_states(args.game, 512, args.seed)
    kl = {arm: kl_from(first, model, states) for arm, model in arms.items()}
    out = write_table(pd.DataFrame(rows), f"resume_fidelity_{args.game}",
                      dict(game=args.game, arch=args.arch, warm=args.warm, steps=args.steps, seed=args.seed,
                           steps_per_s=rates, kl_from_uninterrupted=kl), {}, results_dir=args.results_dir)
    summary = parity_summary(out, args.warm, total).assign(kl_from_uninterrupted=lambda d: d.arm.map(kl))
    print(summary.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"written: {out}")


if __name__ == "__main__":
    main()
