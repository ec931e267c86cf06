"""Which precision a training run computes its CNN in, chosen once per run for the machine it starts on.

``float32`` everywhere, or ``bfloat16`` autocast of the feature extractor (the heads, the loss and the
optimizer stay float32) where the CPU has bf16 instructions (AVX512-BF16 or AMX) and a timing of both
says it is faster, once bf16 training has been shown to learn like float32 (``bf16_shown_to_learn``: a
passing result of ``benchmarks.precision_parity`` in ``data/results/``; until then ``auto`` stays float32,
so no bf16 agent is trained, let alone shipped, on speed alone). The adversarial regimes' PGD runs through
the same CNN, so a bf16 adversarial run also finds its examples with bf16 gradients: ``auto`` gives it bf16
only once a passing ``benchmarks.pgd_precision`` shows those examples as strong against the float32
network as float32's (``pgd_verdict``). On a CPU without bf16 instructions it is
emulated, about 10x slower (AMD EPYC, AVX2 only), so it is never chosen there. Evaluations and the book's
tables always compute in float32.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from barrel_lib.core.provenance import cpu_name  # noqa: F401 (benchmarks and training name the CPU through here too)

PRECISIONS = ("float32", "bfloat16")
CHOICES = ("auto",) + PRECISIONS
BF16_FLAGS = ("avx512_bf16", "amx_bf16")
MIN_GAIN = 1.1  # bf16 must be this much faster in the timing to be chosen
# bf16 learns like float32 when float32's late training score exceeds bf16's by at most PARITY_MARGIN (one seed
# per arm: stock SB3 and ours differed by up to 1.3x per fifth on Breakout) and bf16 turns one batch's PPO
# gradient less than drawing another batch does (``parity_verdict``)
PARITY_MARGIN = 1.25
# bf16's PGD (adversarial regimes) is as strong as float32's when, on every agent measured, the float32 network
# is fooled by bf16's examples at most PGD_MARGIN less often than by float32's, and its loss on them is at least
# PGD_CE_RATIO of its loss on float32's (``pgd_verdict``)
PGD_MARGIN = 0.05
PGD_CE_RATIO = 0.9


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

    def step() -> None:
        with autocast(precision):
            loss = net(x).float().sum()
        loss.backward()

    step()  # warm-up, not timed
    n, start = 0, time.perf_counter()
    while n == 0 or time.perf_counter() - start < seconds:
        step()
        n += 1
    return n * len(x) / (time.perf_counter() - start)


def parity_verdict(late_float32: float, late_bf16: float, grad_cosine: float, between_batches: float) -> tuple[bool, str]:
    """(passes, why): does bf16 training learn like float32? ``late_*``: each arm's mean raw training score
    over the last two fifths of its steps (same seed and budget); ``grad_cosine``: cosine between the PPO
    gradients of one batch computed in float32 and in bf16 from the same weights; ``between_batches``: cosine
    between the float32 gradients of two batches. Passes when float32 scores at most ``PARITY_MARGIN`` times
    bf16 late in training and bf16's gradient is closer to float32's than another batch's is."""
    ratio = late_float32 / late_bf16 if late_bf16 > 0 else float("inf")
    scores_ok, grads_ok = ratio <= PARITY_MARGIN, grad_cosine > between_batches
    why = (f"late training score float32 {late_float32:.1f}, bfloat16 {late_bf16:.1f} (float32/bf16 {ratio:.2f}, "
           f"bar {PARITY_MARGIN}); gradient cosine float32/bf16 {grad_cosine:.4f}, between two batches {between_batches:.4f}")
    return scores_ok and grads_ok, why


def pgd_verdict(summary) -> tuple[bool, str]:
    """(passes, why): is PGD computed under bf16 autocast as strong as float32's? ``summary``: one row per model
    and arm (``benchmarks.pgd_precision``) with ``fooling_rate`` and ``ce_clean_action`` (the examples judged by
    the float32 network: how often its argmax action changed, and its cross-entropy of the clean action) and
    ``minus_float32`` (the arm's fooling rate minus the float32 arm's, paired by state). Passes when on every
    model the bfloat16 arm fools at most ``PGD_MARGIN`` less often than float32 and its cross-entropy is at
    least ``PGD_CE_RATIO`` of float32's (the fooling rate alone saturates at 1 on a weak defense)."""
    bf16 = summary[summary.arm == "bfloat16"].set_index("model")
    fp32 = summary[summary.arm == "float32"].set_index("model")
    if bf16.empty or fp32.empty:
        return False, "needs a float32 and a bfloat16 arm"
    ce_ratio = bf16.ce_clean_action / fp32.ce_clean_action.reindex(bf16.index)
    worst = bf16.minus_float32.idxmin()
    restart = summary[summary.arm == "float32_restart"].minus_float32.abs().max()
    why = (f"over {len(bf16)} agents, bf16 PGD's fooling rate minus float32's, judged in float32: worst "
           f"{bf16.minus_float32[worst]:+.3f} ({worst}: {bf16.fooling_rate[worst]:.3f}; bar -{PGD_MARGIN}; another "
           f"float32 random start moves it by up to {restart:.3f}); float32 cross-entropy of the clean action, "
           f"bf16/float32: lowest {ce_ratio.min():.3f} ({ce_ratio.idxmin()}; bar {PGD_CE_RATIO})")
    return bool(bf16.minus_float32.min() >= -PGD_MARGIN and ce_ratio.min() >= PGD_CE_RATIO), why


def _passing(results_dir: Path, pattern: str) -> str | None:
    """``name: why`` of the first result matching ``pattern`` in ``results_dir`` whose verdict passed, else None."""
    for path in sorted(Path(results_dir).glob(pattern)):
        verdict = json.loads(path.read_text()).get("parameters", {}).get("verdict", {})
        if verdict.get("passes"):
            return f"{path.name}: {verdict['why']}"
    return None


def bf16_shown_to_learn(results_dir: Path | None = None, adversarial: bool = False) -> tuple[bool, str]:
    """(shown, why): the gate ``choose_precision`` puts before bf16 training: a ``precision_parity_*`` result in
    ``results_dir`` (default ``data/results``) that passed ``parity_verdict``, and for an ``adversarial`` run,
    whose PGD computes in bf16 too, a ``pgd_precision`` result that passed ``pgd_verdict``."""
    if results_dir is None:
        from barrel_lib.core.paths import RESULTS_DIR

        results_dir = RESULTS_DIR
    learns = _passing(results_dir, "precision_parity_*.json")
    if learns is None:
        return False, ("no result shows bf16 training learns like float32 yet (run `python -m benchmarks.precision_parity` "
                       "on a bf16 CPU with the queue paused)")
    if not adversarial:
        return True, learns
    attacks = _passing(results_dir, "pgd_precision.json")
    if attacks is None:
        return False, ("no result shows bf16 PGD is as strong as float32's yet, which an adversarial run needs (run "
                       "`python -m benchmarks.pgd_precision` on a bf16 CPU with the queue paused)")
    return True, f"{learns}; {attacks}"


def choose_precision(requested: str = "auto", device: str = "cpu", flags: set[str] | None = None,
                     require_parity: bool = True, adversarial: bool = False) -> tuple[str, str]:
    """(precision, why): ``requested`` unless ``auto``; then bf16 only on a bf16 CPU where it times faster and
    (``require_parity``, as training does; a speed benchmark need not) ``bf16_shown_to_learn`` for the regime
    (``adversarial``: its PGD too)."""
    check_precision(requested)
    if requested != "auto":
        return requested, "asked for"
    if torch.device(device).type != "cpu":
        return "float32", f"device {device}"
    if not cpu_has_bf16(flags):
        return "float32", f"{cpu_name()} has no bf16 instructions ({' / '.join(BF16_FLAGS)})"
    fp32, bf16 = _samples_per_second("float32"), _samples_per_second("bfloat16")
    timing = f"{cpu_name()}: float32 {fp32:.0f}, bfloat16 {bf16:.0f} samples/s (forward+backward, batch 256)"
    if bf16 <= MIN_GAIN * fp32:
        return "float32", timing
    if require_parity:
        shown, why = bf16_shown_to_learn(adversarial=adversarial)
        if not shown:
            return "float32", f"{timing}; bfloat16 is faster, but {why}"
        timing += f"; bf16 learns like float32: {why}"
    return "bfloat16", timing
