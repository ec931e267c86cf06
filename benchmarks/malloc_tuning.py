"""Does glibc's allocator cost the PPO update page faults, and does keeping freed memory mapped win them back?

A PPO minibatch at batch 256 allocates tens of MB of activations and gradients and frees them again. glibc
serves blocks this large with ``mmap`` and hands them back to the kernel on ``free``, so the next minibatch
faults every page in again (and the kernel zeroes each). The three ``MALLOC_*_`` variables below keep such
blocks on the heap and the heap untrimmed, so freed pages are reused already mapped. Same process image,
same computation; only the environment differs, so each arm runs in its own child process, alternating.

python -m benchmarks.malloc_tuning [--arch bam] [--repeats 12] [--rounds 3] [--threads 1]
Pause the training queue first (README, "Sharing the two cores"). Prints per arm the median ms per update
step and the minor page faults per step, and the ratios (glibc default / tuned, and / the same settings made
by ``mallopt`` inside the process; above 1: faster than the default).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

TUNED = {"MALLOC_MMAP_THRESHOLD_": str(32 * 2**20),  # glibc's largest: blocks up to 32 MB come from the heap
         "MALLOC_TRIM_THRESHOLD_": str(4 * 2**30),  # and freed heap is not given back to the kernel
         "MALLOC_TOP_PAD_": str(256 * 2**20)}
# "mallopt": the same settings made from inside the process (``barrel_lib.core.alloc.keep_freed_memory``, what
# training calls), to show they are the environment variables' equal.
ARMS = {"glibc default": {}, "tuned": TUNED, "mallopt": {"BARREL_KEEP_FREED_MEMORY": "1"}}


def child(arch: str, repeats: int, threads: int) -> dict:
    """Median seconds and minor faults per PPO minibatch step (SB3's ``evaluate_actions``, backward, Adam),
    batch 256, uint8 observations with channels-last strides as the rollout buffer hands them."""
    import torch

    from barrel_lib.method.models import build_policy
    from barrel_lib.training.ppo import PPO_HYPERPARAMS

    if os.environ.get("BARREL_KEEP_FREED_MEMORY") == "1":
        from barrel_lib.core.alloc import keep_freed_memory

        if not keep_freed_memory():
            raise SystemExit("mallopt was refused: not glibc?")
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    policy = build_policy(arch, 6)
    opt = torch.optim.Adam(policy.parameters(), lr=2.5e-4, eps=1e-5)
    n = PPO_HYPERPARAMS["batch_size"]
    obs = torch.randint(0, 256, (n, 84, 84, 4), dtype=torch.uint8).permute(0, 3, 1, 2)
    actions = torch.randint(0, 6, (n,))

    def step() -> None:
        values, log_prob, entropy = policy.evaluate_actions(obs, actions)
        loss = -log_prob.mean() + 0.5 * values.pow(2).mean() - 0.01 * entropy.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(3):
        step()
    faults0, times = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, []
    for _ in range(repeats):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults0) / repeats
    return {"seconds": sorted(times)[len(times) // 2], "faults": faults}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--arch", default="bam", choices=("nature", "bam"))
    p.add_argument("--repeats", type=int, default=12)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.repeats < 1 or args.rounds < 1 or args.threads < 1:
        p.error("--repeats, --rounds and --threads must be at least 1")
    if args.child:
        print(json.dumps(child(args.arch, args.repeats, args.threads)))
        return
    from barrel_lib.core.precision import cpu_name

    print(f"machine: {cpu_name()}, {args.threads} thread(s), float32, {args.arch}, batch 256 PPO minibatch steps")
    results: dict[str, list[dict]] = {arm: [] for arm in ARMS}
    for _ in range(args.rounds):
        for arm, extra in ARMS.items():
            env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")} | extra
            out = subprocess.run([sys.executable, "-m", "benchmarks.malloc_tuning", "--child", "--arch", args.arch,
                                  "--repeats", str(args.repeats), "--threads", str(args.threads)],
                                 env=env, capture_output=True, text=True, check=True)
            results[arm].append(json.loads(out.stdout.strip().splitlines()[-1]))
    best = {}
    for arm, rs in results.items():
        best[arm] = min(r["seconds"] for r in rs)
        rounds = ", ".join(f"{1000 * r['seconds']:.1f}" for r in rs)
        print(f"{arm:14s} best of {args.rounds} rounds {1000 * best[arm]:7.1f} ms/step (rounds: {rounds}), "
              f"minor faults/step {sum(r['faults'] for r in rs) / len(rs):,.0f}")
    print(f"ratio glibc default / tuned: {best['glibc default'] / best['tuned']:.2f}, "
          f"glibc default / mallopt: {best['glibc default'] / best['mallopt']:.2f}")


if __name__ == "__main__":
    main()
