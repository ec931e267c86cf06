"""Is the PGD of a bf16 adversarial training run as strong as float32's? The evidence ``precision.choose_precision``
waits for before it trains an adversarial cell in bf16.

python -m benchmarks.pgd_precision [--models MsPacman/bam_adv Breakout/bam_adv ...] [--batches 64]
In a bf16 run the CNN computes under bf16 autocast everywhere in training, the PGD of the adversarial regimes
(PGD-40, eps 0.1, batch 8, label the policy's own argmax) included, so the examples the agent trains on are
found with bf16 gradients. Here, on shipped agents (default: every shipped adversarially trained one) and on
the states their training env shows them (8 envs, sampled actions, every 10th observation batch, as training
attacks them), the same attack runs three times per batch: float32, float32 again from another random start
(how much the start alone changes things), and bf16. Every example is then judged by the float32 network
(how an evaluation and the book's tables compute): the fooling rate (argmax action changed), the float32
cross-entropy of the clean action, the agreement of the perturbations' signs, and each arm's time per
attack. ``precision.pgd_verdict`` turns the fooling rates into the verdict the gate reads from
``data/results/pgd_precision.json``. Run it on a CPU with bf16 instructions with the training queue paused
(README, "Sharing the two cores").
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F

from barrel_lib.method.attacks import pgd_policy
from barrel_lib.training.checkpoints import checkpoint_path, load_model, sha256
from barrel_lib.method.evaluation import policy_actions
from barrel_lib.method.models import obs_logits
from barrel_lib.core.precision import cpu_has_bf16, cpu_name, pgd_verdict
from barrel_lib.training.queue import cells
from barrel_lib.analysis.results import RESULTS_DIR, write_table
from barrel_lib.training.ppo import ADV_EPSILON, ADV_PERIOD, ADV_STEPS, make_train_env

ARMS = ("float32", "float32_restart", "bfloat16")


def training_states(policy, game: str, batches: int, seed: int) -> list[torch.Tensor]:
    """``batches`` observation batches (8 envs, uint8) of the plain training env, every ``ADV_PERIOD``-th one,
    the agent acting with sampled actions: the batches adversarial training would attack."""
    env = make_train_env(game, seed, False)
    act = policy_actions(policy, generator=torch.Generator().manual_seed(seed))
    obs, out = env.reset(), []
    while len(out) < batches:
        for _ in range(ADV_PERIOD):
            obs, *_ = env.step(act(torch.as_tensor(obs)))
        out.append(torch.as_tensor(obs).float() / 255.0)
    env.close()
    return out


def attack_batches(policy, batches: list[torch.Tensor], seed: int) -> pd.DataFrame:
    """Per state and arm: fooled (judged in float32), float32 cross-entropy of the clean action, the sign
    agreement of the perturbation with the float32 arm's; per batch and arm the seconds of the attack."""
    extractor = policy.features_extractor
    rows = []
    for b, x in enumerate(batches):
        with torch.no_grad():
            extractor.precision = "float32"
            clean = obs_logits(policy, x).argmax(1)
        delta = {}
        for arm in ARMS:
            extractor.precision = "bfloat16" if arm == "bfloat16" else "float32"
            torch.manual_seed(seed + 2 * b + (arm == "float32_restart"))  # bf16 starts where float32 does
            start = time.perf_counter()
            adv = pgd_policy(policy, x, ADV_EPSILON, ADV_STEPS).adversarial  # labels: the arm's own argmax, as in training
            seconds = time.perf_counter() - start
            extractor.precision = "float32"
            with torch.no_grad():
                logits = obs_logits(policy, adv)
            delta[arm] = (adv - x).sign().flatten(1)
            agree = (delta[arm] == delta["float32"]).float().mean(1)
            ce = F.cross_entropy(logits, clean, reduction="none")
            for i in range(len(x)):
                rows.append({"batch": b, "state": i, "arm": arm, "fooled": bool(logits[i].argmax() != clean[i]),
                             "ce_clean_action": float(ce[i]), "sign_agreement_with_float32": float(agree[i]),
                             "seconds_per_attack": seconds})
    extractor.precision = "float32"
    return pd.DataFrame(rows)


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per model and arm: fooling rate with its standard error, mean cross-entropy, sign agreement, ms per attack;
    the bf16 and restart arms also get the paired standard error of their fooling-rate difference to float32."""
    out = []
    for (model, arm), g in df.groupby(["model", "arm"], sort=False):
        base = df[(df.model == model) & (df.arm == "float32")].fooled.to_numpy(float)
        diff = g.fooled.to_numpy(float) - base
        n = len(g)
        out.append({"model": model, "arm": arm, "states": n, "fooling_rate": g.fooled.mean(),
                    "fooling_rate_se": g.fooled.std(ddof=1) / np.sqrt(n),
                    "minus_float32": diff.mean(), "minus_float32_se": diff.std(ddof=1) / np.sqrt(n),
                    "ce_clean_action": g.ce_clean_action.mean(),
                    "sign_agreement_with_float32": g.sign_agreement_with_float32.mean(),
                    "ms_per_attack": 1000 * g.groupby("batch").seconds_per_attack.first().median()})
    return pd.DataFrame(out)


def main() -> None:
    shipped = [f"{c.game}/{c.regime}" for c in cells() if c.adversarial and c.bam_form == "sum" and c.is_done()]
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=shipped, help="Game/regime of shipped agents (default: %(default)s)")
    parser.add_argument("--batches", type=int, default=64, help="observation batches of 8 per model")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--results-dir", default=RESULTS_DIR)
    args = parser.parse_args()
    if not cpu_has_bf16():
        raise SystemExit(f"pgd_precision: {cpu_name()} has no bf16 instructions, so bf16 would be emulated about 10x "
                         "slower and no bf16 run trains here: run it on a CPU with avx512_bf16 or AMX")
    if args.batches < 2:
        raise SystemExit(f"--batches must be at least 2 (standard errors), got {args.batches}")
    torch.set_num_threads(args.threads)
    print(f"machine: {cpu_name()}, {args.threads} threads; PGD-{ADV_STEPS}, eps {ADV_EPSILON}, batch 8, "
          f"{args.batches} batches per model; models {args.models}", flush=True)
    frames, shas = [], {}
    for name in args.models:
        game, regime = name.split("/")
        policy, _ = load_model(game, regime)
        shas[name] = sha256(checkpoint_path(game, regime))
        df = attack_batches(policy, training_states(policy, game, args.batches, args.seed), args.seed)
        frames.append(df.assign(model=name))
        print(summarize(frames[-1]).to_string(index=False, float_format=lambda v: f"{v:.4g}"), flush=True)
    summary = summarize(pd.concat(frames))
    passes, why = pgd_verdict(summary)
    parameters = dict(models=args.models, batches=args.batches, seed=args.seed, threads=args.threads,
                      pgd={"epsilon": ADV_EPSILON, "steps": ADV_STEPS, "period": ADV_PERIOD},
                      verdict={"passes": passes, "why": why})
    path = write_table(summary, "pgd_precision", parameters, shas, args.results_dir)
    print(f"verdict: {'passes' if passes else 'fails'}: {why}\nwrote {path}")


if __name__ == "__main__":
    main()
