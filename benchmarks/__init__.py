"""Benchmarks: each compares against the stock way in the same run and prints a ratio and the machine."""

from __future__ import annotations

import argparse


def timing_args(description: str | None, repeats: int) -> argparse.Namespace:
    """The ``--repeats`` / ``--threads`` command line of a timing benchmark, parsed, with torch set to
    that many threads (pause the training queue first: README, "Sharing the two cores")."""
    import torch

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--repeats", type=int, default=repeats)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    return args
