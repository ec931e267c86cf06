"""Which precision a training run computes its CNN in, chosen once per run for the machine it starts on.

``float32`` everywhere, or ``bfloat16`` autocast of the feature extractor (the heads, the loss and the
optimizer stay float32) where the CPU has bf16 instructions (AVX512-BF16 or AMX) and a timing of both
says it is faster. On a CPU without them bf16 is emulated, about 10x slower (AMD EPYC, AVX2 only), so it
is never chosen there. Evaluations and the book's tables always compute in float32.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import torch

PRECISIONS = ("float32", "bfloat16")
CHOICES = ("auto",) + PRECISIONS
BF16_FLAGS = ("avx512_bf16", "amx_bf16")
MIN_GAIN = 1.1  # bf16 must be this much faster in the timing to be chosen


def check_precision(precision: str, allow_auto: bool = True) -> str:
    """Return ``precision`` if valid, else raise an error listing the valid ones."""
    valid = CHOICES if allow_auto else PRECISIONS
    if precision not in valid:
        raise ValueError(f"unknown precision {precision!r}; valid: {', '.join(valid)}")
    return precision


def cpu_flags() -> set[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def cpu_name() -> str:
    """The CPU's model name, for benchmarks and sidecars to say which machine they ran on."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def cpu_has_bf16(flags: set[str] | None = None) -> bool:
    """Whether the CPU computes bfloat16 natively (AVX512-BF16 or AMX)."""
    return bool(set(BF16_FLAGS) & (cpu_flags() if flags is None else flags))


def autocast(precision: str, device: torch.device | str = "cpu"):
    """The autocast context of a precision on a device (disabled for float32)."""
    device_type = torch.device(device).type
    return torch.autocast(device_type=device_type, dtype=torch.bfloat16, enabled=precision == "bfloat16")


def _samples_per_second(precision: str, seconds: float = 1.0) -> float:
    """Forward+backward throughput of a Nature-CNN-sized conv stack on a batch of 256, on the CPU."""
    net = torch.nn.Sequential(
        torch.nn.Conv2d(4, 32, 8, 4), torch.nn.ReLU(), torch.nn.Conv2d(32, 64, 4, 2), torch.nn.ReLU(),
        torch.nn.Conv2d(64, 64, 3, 1), torch.nn.ReLU(), torch.nn.Flatten(), torch.nn.Linear(3136, 512),
    )
    x = torch.rand(256, 4, 84, 84).contiguous(memory_format=torch.channels_last)
    n, start = 0, None
    while start is None or time.perf_counter() - start < seconds:
        with autocast(precision):
            loss = net(x).float().sum()
        loss.backward()
        n += 1
        if n == 1:
            start = time.perf_counter()  # the first pass is warm-up
            n = 0
    return n * len(x) / (time.perf_counter() - start)


def choose_precision(requested: str = "auto", device: str = "cpu", flags: set[str] | None = None) -> tuple[str, str]:
    """(precision, why): ``requested`` unless ``auto``; then bf16 only on a bf16 CPU where it times faster."""
    check_precision(requested)
    if requested != "auto":
        return requested, "asked for"
    if torch.device(device).type != "cpu":
        return "float32", f"device {device}"
    if not cpu_has_bf16(flags):
        return "float32", f"{cpu_name()} has no bf16 instructions ({' / '.join(BF16_FLAGS)})"
    fp32, bf16 = _samples_per_second("float32"), _samples_per_second("bfloat16")
    choice = "bfloat16" if bf16 > MIN_GAIN * fp32 else "float32"
    return choice, f"{cpu_name()}: float32 {fp32:.0f}, bfloat16 {bf16:.0f} samples/s (forward+backward, batch 256)"
