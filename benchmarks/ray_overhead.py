"""Does an idle local Ray slow the training queue? The queue's steps/s over a window without Ray, then over
a window with a local Ray started (``ray.init(num_cpus=2)``, no dashboard, no tasks), read from the
progress bar of the running queue's log. Prints both and their ratio, with the machine's name.

python -m benchmarks.ray_overhead --log /work/logs/queue.log --window 120
Run it while ``make train`` writes its output to the log, with nothing else running.
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

from barrel_lib.core.precision import cpu_name

PROGRESS = re.compile(rb"(\d+)/\d+ \[(\d+):(\d+)(?::(\d+))?<")


def progress(log: Path) -> tuple[int, float]:
    """The last (step, elapsed seconds) tqdm wrote to the log."""
    tail = log.read_bytes()[-4000:]
    step, a, b, c = PROGRESS.findall(tail)[-1]
    secs = int(a) * 3600 + int(b) * 60 + int(c) if c else int(a) * 60 + int(b)
    return int(step), float(secs)


def rate(log: Path, window: float) -> float:
    s0, t0 = progress(log)
    time.sleep(window)
    s1, t1 = progress(log)
    if t1 <= t0:
        raise SystemExit(f"the log {log} did not advance: is the queue running?")
    return (s1 - s0) / (t1 - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--log", type=Path, required=True)
    ap.add_argument("--window", type=float, default=120.0)
    a = ap.parse_args()
    without = rate(a.log, a.window)
    import ray

    ray.init(num_cpus=2, include_dashboard=False)
    time.sleep(10)  # let Ray's processes settle
    with_ray = rate(a.log, a.window)
    ray.shutdown()
    print(f"machine: {cpu_name()}; queue without Ray {without:.1f} steps/s, with an idle local Ray {with_ray:.1f} "
          f"steps/s, ratio {with_ray / without:.2f}", flush=True)


if __name__ == "__main__":
    main()
