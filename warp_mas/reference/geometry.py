"""Grid geometry for the oracles (the reference agents and the NumPy baseline), written apart
from ``warp_mas.rays`` so that no oracle imports the code it checks: boundary cells from a mask
of the whole grid (raster order) rather than face by face, light cells by ``math.floor``."""

from __future__ import annotations

import math

import numpy as np


def lifted_shape(grid) -> tuple[int, int, int]:
    """``(ny, nx)`` as ``(1, ny, nx)``; a 3D shape unchanged."""
    grid = tuple(int(n) for n in grid)
    return (1,) * (3 - len(grid)) + grid


def boundary_cells(grid) -> np.ndarray:
    """Every cell with an index 0 or ``n - 1`` on some axis, in raster order, as ``(n, 3)``
    int32 ``(z, y, x)`` (z = 0 for a 2D grid)."""
    grid = tuple(int(n) for n in grid)
    idx = np.indices(grid).reshape(len(grid), -1).T
    on_boundary = np.any((idx == 0) | (idx == np.array(grid) - 1), axis=1)
    cells = idx[on_boundary]
    if len(grid) == 2:
        cells = np.concatenate([np.zeros((len(cells), 1), cells.dtype), cells], axis=1)
    return np.ascontiguousarray(cells, dtype=np.int32)


def light_cell(position, grid) -> tuple[int, int, int]:
    """The ``(z, y, x)`` cell holding ``position`` (clamped into the grid)."""
    grid = tuple(int(n) for n in grid)
    cell = tuple(min(max(math.floor(float(v)), 0), n - 1) for v, n in zip(position, grid))
    return ((0,) if len(grid) == 2 else ()) + cell


def lifted_point(position) -> np.ndarray:
    """A 2D point ``(y, x)`` at ``(0.5, y, x)``; a 3D point unchanged (float64)."""
    p = [float(v) for v in position]
    return np.array(([0.5] if len(p) == 2 else []) + p, np.float64)


def cell_centres(grid) -> np.ndarray:
    """Centres of all cells, ``grid + (ndim,)``, float64."""
    return np.stack(np.meshgrid(*[np.arange(int(n)) + 0.5 for n in grid], indexing="ij"), axis=-1)
