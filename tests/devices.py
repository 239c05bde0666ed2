"""The Warp device the tests run on: the CPU unless ``WARP_MAS_TEST_DEVICE`` names another
(``WARP_MAS_TEST_DEVICE=cuda:0 python -m pytest`` runs the same suite on a GPU)."""

import os

import warp as wp

DEVICE = os.environ.get("WARP_MAS_TEST_DEVICE", "cpu")

#: Devices to compare against the CPU: every CUDA device Warp sees (none in CI).
GPUS = [str(d) for d in wp.get_cuda_devices()] if wp.is_cuda_available() else []
