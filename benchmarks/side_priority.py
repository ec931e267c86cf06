"""What a job beside the training queue costs it at two priorities: the job's stock `nice -n 5` against `nice -n 19`.

Run it while `make train` and one side job run (the queue's progress bar redirected to a log, as the running page
starts it): it alternates the job's nice value between the two, measures over each window the queue's steps/s
(from the step counter of its progress bar) and the job's CPU seconds (from /proc), and prints each arm's mean and
the ratios nice 19 / nice 5, with the machine.

    python -m benchmarks.side_priority --log /work/logs/train-1210.log --pid 28354 --seconds 240 --repeats 2

Raising a job's nice value back from 19 to 5 needs root (or CAP_SYS_NICE); the job ends at nice 19.
"""

from __future__ import annotations

import argparse
import os
import re
import time
from pathlib import Path

STEP = re.compile(rb"(\d+)/(\d+) \[")


def queue_step(log: Path) -> int:
    """The last step count the queue's progress bar wrote to ``log``."""
    with open(log, "rb") as f:
        f.seek(max(0, log.stat().st_size - 4000))
        hits = STEP.findall(f.read())
    if not hits:
        raise SystemExit(f"no progress-bar step count in the last 4,000 bytes of {log}: is it the log of `make train`?")
    return int(hits[-1][0])


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def window(log: Path, pid: int, seconds: float) -> tuple[float, float]:
    s0, c0, t0 = queue_step(log), cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    s1, c1, t1 = queue_step(log), cpu_seconds(pid), time.monotonic()
    return (s1 - s0) / (t1 - t0), (c1 - c0) / (t1 - t0)


def main() -> None:
    from barrel_lib.core.provenance import cpu_name

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, required=True, help="the file `make train`'s output goes to")
    ap.add_argument("--pid", type=int, required=True, help="the side job's process id")
    ap.add_argument("--seconds", type=float, default=240, help="length of each window")
    ap.add_argument("--repeats", type=int, default=2, help="windows per arm, alternating")
    a = ap.parse_args()
    arms: dict[int, list[tuple[float, float]]] = {5: [], 19: []}
    for _ in range(a.repeats):
        for nice in arms:
            os.setpriority(os.PRIO_PROCESS, a.pid, nice)
            rate, cpu = window(a.log, a.pid, a.seconds)
            arms[nice].append((rate, cpu))
            print(f"job at nice {nice:2d}: queue {rate:6.1f} steps/s, job {100 * cpu:5.1f}% of a core", flush=True)
    mean = {n: [sum(x[i] for x in v) / len(v) for i in (0, 1)] for n, v in arms.items()}
    print(f"{cpu_name()}: queue {mean[19][0]:.1f} steps/s with the job at nice 19, {mean[5][0]:.1f} at nice 5 "
          f"(x{mean[19][0] / mean[5][0]:.2f}); the job {100 * mean[19][1]:.0f}% of a core at nice 19, "
          f"{100 * mean[5][1]:.0f}% at nice 5 (x{mean[19][1] / mean[5][1]:.2f})")


if __name__ == "__main__":
    main()
