"""Shared test setup: Warp on the CPU, quietly, with its kernel cache in one place."""

import os

import numpy as np
import pytest
import warp as wp

from warp_mas.quiet import quiet_warp  # noqa: E402

quiet_warp()
os.environ.setdefault("MPLBACKEND", "Agg")

DEVICE = "cpu"


@pytest.fixture
def device():
    return DEVICE


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
