"""Shared test setup: Warp on the CPU, quietly, with its kernel cache in one place."""

import os

import numpy as np
import pytest
import warp as wp

wp.config.quiet = True
os.environ.setdefault("MPLBACKEND", "Agg")

DEVICE = "cpu"


@pytest.fixture
def device():
    return DEVICE


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
