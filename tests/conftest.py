"""Shared test setup: Warp quietly; the device comes from ``tests/devices.py``."""

import os

import numpy as np
import pytest

from warp_mas.quiet import quiet_warp  # noqa: E402

quiet_warp()
os.environ.setdefault("MPLBACKEND", "Agg")

@pytest.fixture
def rng():
    return np.random.default_rng(12345)
