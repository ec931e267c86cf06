"""Which memory layout should the CNN's input have, per precision? Channels-last against the stock NCHW.

python -m benchmarks.layout_speed [--repeats 15] [--threads 2]
For each precision this CPU runs natively (float32; bf16 where it has bf16 instructions) and each
architecture, the same function in both layouts, alternating (so drift in the machine's speed hits both
alike), median ms of: the PPO update's forward+backward at batch 256, the rollout's forward at batch 8
(no gradient), and one PGD step's input gradient at batch 8. Prints the ratio NCHW / channels-last (above 1:
channels-last is faster; ``models.NatureCNN`` always takes channels-last). Pause the training queue first (README, "Sharing the two cores").
"""

from __future__ import annotations

import time

import gymnasium as gym
import torch

from benchmarks import timing_args
from barrel_lib.method.models import NatureCNN
from barrel_lib.core.precision import PRECISIONS, cpu_has_bf16, cpu_name

OBS = gym.spaces.Box(0, 255, (4, 84, 84), dtype="uint8")


def workloads(net: NatureCNN, head: torch.nn.Module) -> dict:
    """The three calls of training on the network, each a function of its input batch."""

    def update(x):  # forward+backward to the parameters (PPO's minibatch)
        head(net(x)).sum().backward()

    def rollout(x):
        with torch.no_grad():
            head(net(x))

    def pgd_step(x):  # gradient to the input only
        x = x.clone().requires_grad_()
        head(net(x)).sum().backward(inputs=[x])

    return {"update@256": (update, 256), "rollout@8": (rollout, 8), "pgd_step@8": (pgd_step, 8)}


def seconds(fn, x) -> float:
    start = time.perf_counter()
    fn(x)
    return time.perf_counter() - start


def main() -> None:
    args = timing_args(__doc__, 15)
    precisions = [p for p in PRECISIONS if p == "float32" or cpu_has_bf16()]
    print(f"machine: {cpu_name()}, {args.threads} threads; precisions {precisions} (bf16 only where native)")
    gen = torch.Generator().manual_seed(0)
    for precision in precisions:
        for arch in ("nature", "bam"):
            net = NatureCNN(OBS, bam=arch == "bam", precision=precision)
            head = torch.nn.Linear(512, 9)
            for name, (fn, batch) in workloads(net, head).items():
                x = torch.randint(0, 256, (batch, 4, 84, 84), generator=gen).float() / 255
                for layout in (True, False):
                    net.channels_last = layout
                    fn(x)  # warm-up
                times = {True: [], False: []}
                for _ in range(args.repeats):
                    for layout in (True, False):
                        net.channels_last = layout
                        times[layout].append(seconds(fn, x))
                ms = {layout: 1000 * sorted(t)[len(t) // 2] for layout, t in times.items()}
                print(f"{precision:9} {arch:6} {name:11} channels-last {ms[True]:7.2f} ms, NCHW {ms[False]:7.2f} ms: "
                      f"NCHW / channels-last {ms[False] / ms[True]:.2f}", flush=True)
                net.channels_last = True


if __name__ == "__main__":
    main()
