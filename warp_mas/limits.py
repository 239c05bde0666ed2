"""Numeric limits of the kernels, computed from the formats they use, and the checks that refuse
input past them before any work (``ValueError`` naming the field and the value).

* Bresenham records are fixed point (``warp_mas.kernels.records``): an int64 sum of deposits of
  at most ``2**40`` each holds ``MAX_FIXED_RECORDS = 2**23 - 1`` of them. Every ray of a light
  deposits at most once in a cell (the major axis moves at every step), and every ray of a light
  passes through the light's cell, so a light may cast at most that many rays: the grid's
  boundary cells (``boundary_cell_count``) must not exceed it.
* Exact-mode sub-cell samples are indexed by a float32 ``j`` in the R2 sequence
  (``kernels.exact.sample_point``): every index is exact below ``2**24`` (``MAX_SAMPLES``).
  Their records are float64 and cannot wrap.
* Shading is computed in float64 and stored in float32, and a light's radiance
  ``intensity * color`` is a float32 on the device: both must stay below ``FLOAT32_MAX``. The
  falloff is at most ``1 / MIN_DISTANCE`` (2, ``inverse``) or ``1 / MIN_DISTANCE**2`` (4,
  ``inverse_square``) and a transmittance at most 1, so ``check_shading_range`` bounds every
  per-light and combined value without running anything.
"""

from __future__ import annotations

import numpy as np

from .kernels.records import MAX_FIXED_RECORDS

FLOAT32_MAX = float(np.finfo(np.float32).max)
#: Sub-cell samples per cell whose float32 indices are all exact.
MAX_SAMPLES = 2**24
#: The shading kernels clamp distances below this (``kernels.shading.MIN_DISTANCE``).
MIN_DISTANCE = 0.5
#: The largest factor each falloff reaches.
MAX_FALLOFF = {"none": 1.0, "inverse": 1.0 / MIN_DISTANCE, "inverse_square": 1.0 / MIN_DISTANCE**2}


def boundary_cell_count(grid) -> int:
    """Cells on the boundary of a grid (the Bresenham rays of one light), without listing them."""
    grid = [int(n) for n in grid]
    return int(np.prod(grid, dtype=object) - np.prod([max(n - 2, 0) for n in grid], dtype=object))


def check_record_limits(grid, method: str, samples: int) -> None:
    """Refuse a grid (Bresenham) or a sample count (exact) whose records could overflow."""
    if method == "bresenham":
        rays = boundary_cell_count(grid)
        if rays > MAX_FIXED_RECORDS:
            raise ValueError(
                f"grid shape {tuple(grid)} has {rays} boundary cells: method='bresenham' casts one ray per "
                f"boundary cell, and more than {MAX_FIXED_RECORDS} (2**23 - 1) rays through one cell would wrap "
                f"its fixed-point record (int64, 2**40 per ray); use method='exact' or a smaller grid")
    elif samples > MAX_SAMPLES:
        raise ValueError(f"samples must be <= {MAX_SAMPLES} (2**24: sample indices are float32 in the kernel), "
                         f"got samples={samples!r}")


def check_shading_range(lights, combine: str) -> None:
    """Refuse lights whose shading (per light or combined) could overflow float32."""
    total = 0.0
    for i, light in enumerate(lights):
        radiance = np.float64(light.intensity) * np.asarray(light.color, np.float64)
        peak = float(radiance.max()) * MAX_FALLOFF[light.falloff]
        if peak > FLOAT32_MAX:
            raise ValueError(
                f"lights[{i}]: intensity * color * falloff reaches {peak:.3g} (intensity={light.intensity!r}, "
                f"color={light.color!r}, falloff={light.falloff!r}), past float32's {FLOAT32_MAX:.4g}: the shading "
                f"would be inf")
        total += peak
    if combine == "sum" and total > FLOAT32_MAX:
        raise ValueError(f"combine='sum' of {len(lights)} lights reaches {total:.3g}, past float32's "
                         f"{FLOAT32_MAX:.4g}: lower the lights' intensity")
