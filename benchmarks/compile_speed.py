"""Would ``torch.compile`` speed up training on this CPU? The PPO update's forward+backward (batch 256) and
the PGD's input gradient (batch 8), eager against the features extractor compiled by inductor, in one
process, alternating, for Nature-CNN and BAM-CNN (float32, channels-last as in training).

python -m benchmarks.compile_speed [--repeats 10] [--threads 2]
Pause the training queue first (README, "Sharing the two cores"). Prints a ratio per case (compiled /
eager; above 1 is faster) and the compile time.
"""

from __future__ import annotations

import time

import torch

from benchmarks import timing_args

from barrel_lib.method.attacks import frozen
from barrel_lib.method.models import build_policy
from barrel_lib.core.precision import cpu_name
from barrel_lib.training.ppo import ADV_STEPS, N_ENVS, PPO_HYPERPARAMS


def update_pass(policy, extract, x: torch.Tensor) -> None:
    """One forward+backward to the parameters, as a PPO minibatch (a stand-in loss on both heads)."""
    policy.zero_grad(set_to_none=True)
    pi, vf = policy.mlp_extractor(extract(x))
    (policy.action_net(pi).logsumexp(1).mean() + policy.value_net(vf).mean()).backward()


def input_pass(policy, extract, x: torch.Tensor) -> torch.Tensor:
    """One forward+backward to the input, as a PGD iteration (parameters frozen)."""
    x = x.clone().requires_grad_()
    with frozen(policy):
        pi, _ = policy.mlp_extractor(extract(x))
        policy.action_net(pi).logsumexp(1).sum().backward()
    return x.grad


def rate(fn, samples: int, repeats: int) -> float:
    """Samples per second of ``fn`` over ``repeats`` calls, after two warm-up calls."""
    fn(), fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return samples * repeats / (time.perf_counter() - start)


def main() -> None:
    args = timing_args(__doc__, 10)
    print(f"machine: {cpu_name()}, {args.threads} threads, float32, torch {torch.__version__}")
    batch = PPO_HYPERPARAMS["batch_size"]
    for arch in ("nature", "bam"):
        torch.manual_seed(0)
        policy = build_policy(arch, 6)
        eager = policy.features_extractor
        start = time.perf_counter()
        compiled = torch.compile(eager)
        big = (torch.rand(batch, 4, 84, 84) * 255).contiguous(memory_format=torch.channels_last)
        small = (torch.rand(N_ENVS, 4, 84, 84) * 255).contiguous(memory_format=torch.channels_last)
        update_pass(policy, compiled, big)
        input_pass(policy, compiled, small)
        compile_s = time.perf_counter() - start
        for case, fn, x, repeats in (("update, batch 256", update_pass, big, args.repeats),
                                     (f"PGD step, batch {N_ENVS}", input_pass, small, args.repeats * ADV_STEPS // 4)):
            e1 = rate(lambda: fn(policy, eager, x), len(x), repeats)
            c = rate(lambda: fn(policy, compiled, x), len(x), repeats)
            e2 = rate(lambda: fn(policy, eager, x), len(x), repeats)
            eager_best = max(e1, e2)
            print(f"{arch:6s} {case:18s} eager {eager_best:7.0f} samples/s (runs {e1:.0f}, {e2:.0f}), compiled {c:7.0f}, "
                  f"ratio {c / eager_best:.2f}")
        print(f"{arch:6s} compile time {compile_s:.0f} s")


if __name__ == "__main__":
    main()
