"""Shared fixtures: small policies and deterministic torch settings; one torch thread per pytest-xdist worker
(`make test` runs one worker per core), and the time each test file took at the end of the run."""

import os
from collections import defaultdict

import pytest
import torch

from barrel_lib.method.models import build_policy


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)


@pytest.fixture
def bam_policy():
    return build_policy("bam", 4).eval()


@pytest.fixture
def nature_policy():
    return build_policy("nature", 4).eval()


if os.environ.get("PYTEST_XDIST_WORKER"):  # a worker per core: more threads would fight over the cores
    torch.set_num_threads(1)

_FILE_SECONDS: dict[str, float] = defaultdict(float)


def pytest_runtest_logreport(report) -> None:
    _FILE_SECONDS[report.nodeid.split("::")[0]] += report.duration  # setup, call and teardown of each test


def pytest_terminal_summary(terminalreporter) -> None:
    if _FILE_SECONDS:
        terminalreporter.section("seconds per test file (summed over its tests; workers run files side by side)")
        for path, s in sorted(_FILE_SECONDS.items(), key=lambda kv: -kv[1]):
            terminalreporter.write_line(f"{s:8.0f}  {path}")
