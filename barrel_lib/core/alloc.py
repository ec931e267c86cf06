"""Keep freed memory mapped, so each PPO minibatch does not page-fault its tens of MB in anew.

glibc serves blocks above its mmap threshold with ``mmap`` and unmaps them on ``free``; it raises the
threshold as large blocks are freed, but PyTorch's activations and gradients at batch 256 (the input alone
is 29 MB as float32) still come and go through the kernel, which faults and zeroes every page again on the
next minibatch (``benchmarks.malloc_tuning`` counts the faults and times the step with and without).
``keep_freed_memory`` sets glibc's ``mallopt`` so blocks up to 32 MB (glibc's largest threshold) come from
the heap and the heap is not trimmed: freed pages are reused already mapped. It changes where memory comes
from, never a value computed. Elsewhere than glibc (macOS, musl) it does nothing and says so.
"""

from __future__ import annotations

import ctypes
import ctypes.util

# glibc's malloc.h
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3
SETTINGS = {M_MMAP_THRESHOLD: 32 * 2**20, M_TRIM_THRESHOLD: 2**31 - 1, M_TOP_PAD: 256 * 2**20}


def keep_freed_memory() -> bool:
    """Apply ``SETTINGS`` through glibc's ``mallopt``; True if every one was taken, False without glibc."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return all(mallopt(param, value) == 1 for param, value in SETTINGS.items())
