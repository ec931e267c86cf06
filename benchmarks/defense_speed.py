"""Defense-table speed: our pipeline (decide: clean forward, Foolbox PGD-40, attacked forward, recovery)
against the bare PGD passes on the same states (40 forward + input-gradient passes, nothing else), per
batch size, in one run. Prints the machine, both rates and their ratio.

python -m benchmarks.defense_speed --game MsPacman --states 512 --batches 32 64 128 256
Pause the training queue first: two torch processes on two cores distort both numbers.
"""

from __future__ import annotations

import argparse
import time

import torch

from barrel_lib.training.checkpoints import load_model
from barrel_lib.method.decide import PGD_STEPS, Setting
from barrel_lib.method.models import obs_logits
from barrel_lib.core.precision import cpu_name
from barrel_lib.analysis.tables import decisions_on, defense_states


def bare_pgd(policy, states: torch.Tensor, eps: float, batch: int, steps: int = PGD_STEPS) -> None:
    """The irreducible work: ``steps`` forward + input-gradient passes per state, sign step, projection."""
    for p in policy.parameters():
        p.requires_grad_(False)
    for i in range(0, len(states), batch):
        x0 = states[i:i + batch].float() / 255.0
        with torch.no_grad():
            y = obs_logits(policy, x0).argmax(1)
        x = (x0 + torch.empty_like(x0).uniform_(-eps, eps)).clamp(0, 1)
        for _ in range(steps):
            x.requires_grad_(True)
            loss = torch.nn.functional.cross_entropy(obs_logits(policy, x), y)
            (g,) = torch.autograd.grad(loss, x)
            x = torch.min(torch.max(x.detach() + eps / 30 * g.sign(), x0 - eps), x0 + eps).clamp(0, 1)
    for p in policy.parameters():
        p.requires_grad_(True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--game", default="MsPacman")
    ap.add_argument("--states", type=int, default=512)
    ap.add_argument("--eps", type=float, default=0.05)
    ap.add_argument("--batches", type=int, nargs="+", default=[32, 64, 128, 256])
    a = ap.parse_args()
    torch.set_num_threads(2)
    policy, _ = load_model(a.game, "bam_adv")
    states, _ = defense_states(a.game, episodes=2, max_states=a.states)
    print(f"machine: {cpu_name()}, {torch.get_num_threads()} threads; {len(states)} {a.game} states, eps {a.eps}", flush=True)
    for batch in a.batches:
        t0 = time.perf_counter()
        decisions_on(policy, states, Setting(a.eps, "mask"), batch)
        ours = len(states) / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        bare_pgd(policy, states, a.eps, batch)
        bare = len(states) / (time.perf_counter() - t0)
        print(f"batch {batch}: ours {ours:.1f} states/s, bare PGD passes {bare:.1f} states/s, ratio {bare / ours:.2f}", flush=True)


if __name__ == "__main__":
    main()
