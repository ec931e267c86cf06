"""Does bf16 training learn like float32? The evidence ``precision.choose_precision`` waits for before any bf16 run.

python -m benchmarks.precision_parity --game MsPacman --arch nature --steps 300000 [--arms float32 bfloat16]
Two arms, the same seed, schedules and budget, the CNN in float32 and under bf16 autocast (the heads, the
loss and Adam stay float32 in both, as in training). Per arm, every training game's raw score (the learning
curves side by side: ``reference.parity_summary``'s fifths). Then the PPO gradient of one batch of the last
trained arm's last rollout, from the same weights in both precisions: their cosine and relative difference,
beside the cosine between the float32 gradients of two different batches (how much a gradient varies
anyway). ``precision.parity_verdict`` turns the late scores and the gradient cosine into the verdict the
gate reads from ``data/results/precision_parity_<game>.json``. Run it on a CPU with bf16 instructions, with
the training queue paused (README, "Sharing the two cores"); elsewhere bf16 is emulated about 10x slower
and the benchmark refuses the bf16 arm unless ``--emulated`` is given.
"""

from __future__ import annotations

import json

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import PPO

from benchmarks.learning_parity import arms_parser, run_arms
from barrel_lib.core.precision import PRECISIONS, cpu_has_bf16, cpu_name, parity_verdict
from barrel_lib.training.reference import arm_fifths, parity_summary
from barrel_lib.training.ppo import PPO_HYPERPARAMS, make_ppo, make_train_env

BATCH = PPO_HYPERPARAMS["batch_size"]


def ppo_loss(model: PPO, batch, clip: float = PPO_HYPERPARAMS["clip_range"]) -> torch.Tensor:
    """SB3 PPO's loss on one rollout batch, as ``PPO.train`` computes it (advantages normalised per batch;
    the clip range at its initial value, so the policy term is not clipped away at the schedule's end)."""
    values, log_prob, entropy = model.policy.evaluate_actions(batch.observations, batch.actions.long().flatten())
    adv = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)
    ratio = torch.exp(log_prob - batch.old_log_prob)
    policy_loss = -torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip, 1 + clip)).mean()
    value_loss = F.mse_loss(batch.returns, values.flatten())
    return policy_loss + model.ent_coef * -entropy.mean() + model.vf_coef * value_loss


def gradient(model: PPO, batch, precision: str) -> torch.Tensor:
    """The flattened gradient of ``ppo_loss`` on ``batch`` with the CNN computing in ``precision``."""
    extractor = model.policy.features_extractor
    kept, extractor.precision = extractor.precision, precision
    try:
        model.policy.zero_grad()
        ppo_loss(model, batch).backward()
        return torch.cat([p.grad.flatten() for p in model.policy.parameters() if p.grad is not None]).clone()
    finally:
        extractor.precision = kept
        model.policy.zero_grad()


def gradient_check(model: PPO, seed: int = 0) -> dict[str, float]:
    """float32 against bf16 on one batch of the model's last rollout, and float32 on two batches."""
    np.random.seed(seed)  # the rollout buffer draws its batches from numpy's global generator
    first, second = list(model.rollout_buffer.get(BATCH))[:2]
    g32, g16 = gradient(model, first, "float32"), gradient(model, first, "bfloat16")
    other = gradient(model, second, "float32")
    cos = lambda a, b: float(F.cosine_similarity(a, b, dim=0))
    return {"cosine": cos(g32, g16), "relative_difference": float((g16 - g32).norm() / g32.norm()),
            "cosine_between_batches": cos(g32, other), "batch": BATCH}


def late_scores(summary) -> dict[str, float]:
    """Each arm's mean training score over the last two fifths of the steps."""
    fifths = [c for c in summary.columns if c.startswith("to_")][-2:]
    return {row.arm: float(np.nanmean([getattr(row, c) for c in fifths])) for row in summary.itertuples()}


def main() -> None:
    parser = arms_parser(__doc__, 300_000)
    parser.add_argument("--arch", default="nature", choices=["nature", "bam"])
    parser.add_argument("--arms", nargs="+", choices=PRECISIONS, help="arms to run (default both); the other's rows are kept")
    parser.add_argument("--emulated", action="store_true", help="allow the bf16 arm on a CPU without bf16 instructions")
    args = parser.parse_args()
    run = args.arms or list(PRECISIONS)
    if "bfloat16" in run and not cpu_has_bf16() and not args.emulated:
        raise SystemExit(f"precision_parity: {cpu_name()} has no bf16 instructions, so the bf16 arm would be emulated "
                         "about 10x slower: run it on a CPU with avx512_bf16 or AMX (or pass --emulated)")
    torch.set_num_threads(2)
    print(f"machine: {cpu_name()}; {args.game} {args.arch}, {args.steps} steps per arm, seed {args.seed}, arms {run}", flush=True)
    arms = {p: (lambda p=p: make_ppo(make_train_env(args.game, args.seed, False), args.arch, args.seed, device="cpu",
                                      precision=p)) for p in PRECISIONS}

    def evidence(models: dict[str, PPO], df) -> dict:
        grads = gradient_check(models[run[-1]], args.seed)
        late = late_scores(arm_fifths(df))
        if set(late) < set(PRECISIONS):
            return {"gradients": grads}  # one arm so far: no verdict
        passes, why = parity_verdict(late["float32"], late["bfloat16"], grads["cosine"], grads["cosine_between_batches"])
        return {"gradients": grads, "late_scores": late, "verdict": {"passes": passes, "why": why}}

    out, _ = run_arms(arms, run, f"precision_parity_{args.game}",
                      dict(game=args.game, arch=args.arch, steps=args.steps, seed=args.seed), args.results_dir, evidence)
    print(parity_summary(out).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    meta = json.loads(out.with_suffix(".json").read_text())["parameters"]
    print(f"gradients of one batch: {meta['gradients']}")
    print(f"verdict: {meta.get('verdict', 'needs both arms')}")


if __name__ == "__main__":
    main()
