"""The one sampling rule of the tests that replay shipped agents' games: ``k`` of ``items``, drawn from ``seed``
(the commit's hash, so a failure comes back on its commit); ``BARREL_REPLAY_ALL=1`` takes every item."""

import os
import random


def replayed(items, k: int, seed: str) -> list:
    items = sorted(items)
    if os.environ.get("BARREL_REPLAY_ALL") == "1":
        return items
    return sorted(random.Random(seed).sample(items, min(k, len(items))))
