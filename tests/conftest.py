"""Shared fixtures: small policies and deterministic torch settings."""

import pytest
import torch

from barrel_lib.models import build_policy


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)


@pytest.fixture
def bam_policy():
    return build_policy("bam", 4).eval()


@pytest.fixture
def nature_policy():
    return build_policy("nature", 4).eval()
