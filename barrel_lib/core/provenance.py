"""What a result was computed with: the repository's commit, the versions of the packages that decide what a
checkpoint computes, and the CPU. Every module that records provenance (checkpoints, results, training,
benchmarks) takes it from here, so none of them needs another's imports."""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path

from barrel_lib.core.paths import REPO_ROOT

TRACKED_PACKAGES = ("torch", "stable-baselines3", "gymnasium", "ale-py", "envpool", "foolbox", "safetensors", "numpy")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that decide what a checkpoint computes."""
    return {name: metadata.version(name) for name in TRACKED_PACKAGES}


def git_commit() -> str:
    """The repository's current commit, or ``unknown`` outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cpu_name() -> str:
    """The CPU's model name, for benchmarks and sidecars to say which machine they ran on."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
