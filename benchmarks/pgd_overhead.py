"""What the PGD of adversarial training costs beyond the network: Foolbox's LinfPGD against the same examples
computed op for op without Foolbox (``attacks.linf_pgd_examples``), and both against the floor, the 40
forward+backward passes alone. Batch 8 (one observation batch of the 8 training envs), PGD-40, eps 0.1.

python -m benchmarks.pgd_overhead [--repeats 20]
Pause the training queue first (README, "Sharing the two cores"). Checks that both give the same examples.
"""

from __future__ import annotations

import time

import torch

from benchmarks import timing_args

from barrel_lib.method.attacks import frozen, linf_pgd_examples, pgd_policy
from barrel_lib.method.models import obs_logits
from barrel_lib.core.precision import cpu_name
from barrel_lib.training.ppo import ADV_EPSILON, ADV_STEPS, N_ENVS, make_ppo, make_train_env


def floor(policy, obs: torch.Tensor, labels: torch.Tensor, steps: int) -> None:
    """The passes PGD cannot do without: ``steps`` forward+backward to the input."""
    with frozen(policy):
        for _ in range(steps):
            x = obs.clone().requires_grad_()
            torch.nn.functional.cross_entropy(obs_logits(policy, x), labels, reduction="none").sum().backward()


def main() -> None:
    args = timing_args(__doc__, 20)
    print(f"machine: {cpu_name()}, {args.threads} threads, float32; batch {N_ENVS}, PGD-{ADV_STEPS}, eps {ADV_EPSILON}")
    for arch in ("nature", "bam"):
        policy = make_ppo(make_train_env("MsPacman", 0, False), arch, 0, device="cpu").policy
        obs = torch.randint(0, 256, (N_ENVS, 4, 84, 84), generator=torch.Generator().manual_seed(0)).float() / 255
        with torch.no_grad():
            labels = obs_logits(policy, obs).argmax(1)
        torch.manual_seed(1)
        a = pgd_policy(policy, obs, ADV_EPSILON, ADV_STEPS, labels).adversarial
        torch.manual_seed(1)
        with frozen(policy):
            b = linf_pgd_examples(lambda o: obs_logits(policy, o), obs, labels, ADV_EPSILON, ADV_STEPS)
        same = torch.equal(a, b)
        runs = {
            "foolbox": lambda: pgd_policy(policy, obs, ADV_EPSILON, ADV_STEPS, labels),
            "direct": lambda: linf_pgd_examples(lambda o: obs_logits(policy, o), obs, labels, ADV_EPSILON, ADV_STEPS),
            "floor": lambda: floor(policy, obs, labels, ADV_STEPS),
        }
        times = {k: [] for k in runs}
        for fn in runs.values():
            fn()  # warm-up
        for _ in range(args.repeats):  # interleaved, so drift in the machine's speed hits all three alike
            for name, fn in runs.items():
                start = time.perf_counter()
                if name == "direct":
                    with frozen(policy):
                        fn()
                else:
                    fn()
                times[name].append(time.perf_counter() - start)
        ms = {k: 1000 * sorted(v)[len(v) // 2] for k, v in times.items()}
        print(f"{arch}: same examples: {same}; median ms per attack: foolbox {ms['foolbox']:.1f}, "
              f"direct {ms['direct']:.1f}, floor {ms['floor']:.1f}; ratio foolbox/direct "
              f"{ms['foolbox'] / ms['direct']:.3f}, direct/floor {ms['direct'] / ms['floor']:.3f}", flush=True)


if __name__ == "__main__":
    main()
