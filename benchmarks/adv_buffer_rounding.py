"""What the rollout buffer's uint8 storage does to adversarial training's attacked observations.

python -m benchmarks.adv_buffer_rounding --game MsPacman --regime bam_adv --states 320
In the adversarial regimes the agent acts on PGD examples (float32 in [0, 255]), but SB3 keeps observations in
the observation space's dtype, uint8, so the PPO update trains on their floor (up to 1/255 per pixel lower),
with the log-probabilities the rollout computed on the unrounded ones. This measures the difference on
states of random play: PGD as in training (eps 0.1, 40 steps, labels the argmax actions) against a shipped
policy, then the policy on the attacked states as acted on and as stored (through the training's own
buffer): mean KL, the share of states whose argmax agrees, the mean pixel loss, and the ratio
pi(a | stored) / pi(a | acted on) of a sampled action against PPO's clip range (0.1 at the start, annealed
to 0). Reads a checkpoint and plays no game (a minute or two on one thread).
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
import torch

from benchmarks.park_precision import compare, log_probs
from benchmarks.resume_fidelity import probe_states
from barrel_lib.method.attacks import pgd_policy
from barrel_lib.training.checkpoints import load_model
from barrel_lib.core.precision import cpu_name
from barrel_lib.analysis.results import RESULTS_DIR, write_table
from barrel_lib.training.ppo import ADV_EPSILON, ADV_STEPS, ChannelsLastRolloutBuffer, PPO_HYPERPARAMS


def stored(policy, attacked: np.ndarray) -> torch.Tensor:
    """Observations (N, 4, 84, 84), float in [0, 255], as the training's rollout buffer keeps them."""
    n = len(attacked)
    buffer = ChannelsLastRolloutBuffer(1, policy.observation_space, policy.action_space, "cpu", n_envs=n)
    buffer.add(attacked, np.zeros(n), np.zeros(n), np.zeros(n), torch.zeros(n), torch.zeros(n))
    return torch.as_tensor(np.moveaxis(buffer.observations[0], -1, 1)).float()


def rounding_effect(policy, states: torch.Tensor, steps: int = ADV_STEPS, batch: int = 8,
                    generator: torch.Generator | None = None) -> dict[str, float]:
    """PGD examples of ``states`` (in [0, 1]) against ``policy``, as acted on and as stored: see the module."""
    acted, kept = [], []
    for i in range(0, len(states), batch):
        adv = pgd_policy(policy, states[i:i + batch], ADV_EPSILON, steps).adversarial * 255.0
        acted.append(adv)
        kept.append(stored(policy, adv.numpy()))
    acted, kept = torch.cat(acted), torch.cat(kept)
    p, q = log_probs(policy, acted / 255.0), log_probs(policy, kept / 255.0)
    a = torch.multinomial(p.exp(), 1, generator=generator)[:, 0]
    ratio = (q - p)[torch.arange(len(a)), a].exp()
    clip = PPO_HYPERPARAMS["clip_range"]
    return {**compare(p, q), "pixel_loss": float((acted - kept).mean()),
            "ratio_outside_clip": float(((ratio - 1).abs() > clip).float().mean()),
            "max_ratio_change": float((ratio - 1).abs().max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--game", default="MsPacman")
    parser.add_argument("--regime", nargs="+", default=["bam_adv", "nature"])
    parser.add_argument("--states", type=int, default=320)
    parser.add_argument("--results-dir", default=str(RESULTS_DIR))
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    states = probe_states(args.game, args.states, 0)
    rows = []
    for regime in args.regime:
        policy, _ = load_model(args.game, regime)
        rows.append({"regime": regime, **rounding_effect(policy, states, generator=torch.Generator().manual_seed(0))})
    df = pd.DataFrame(rows)
    out = write_table(df, f"adv_buffer_rounding_{args.game}", dict(game=args.game, states=args.states,
                      epsilon=ADV_EPSILON, steps=ADV_STEPS), {}, results_dir=args.results_dir)
    print(f"machine: {cpu_name()}; {args.game}, {args.states} states of random play, PGD eps {ADV_EPSILON}, {ADV_STEPS} steps")
    print(df.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"written: {out}")


if __name__ == "__main__":
    main()
