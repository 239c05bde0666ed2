"""Ray geometry shared by every propagation method: boundary cells, light cells, and the
lifting of 2D grids to one-cell-thick 3D slabs so that the kernels have one code path.

A 2D grid ``(ny, nx)`` is computed as ``(1, ny, nx)``; a 2D position ``(y, x)`` becomes
``(0.5, y, x)``, the middle of that single layer, so that no ray ever moves along z.
"""

from __future__ import annotations

import functools

import numpy as np


def volume_shape(grid: tuple[int, ...]) -> tuple[int, int, int]:
    """``(ny, nx)`` -> ``(1, ny, nx)``; a 3D shape is returned unchanged."""
    grid = tuple(int(n) for n in grid)
    return (1,) * (3 - len(grid)) + grid


def volume_positions(positions, ndim: int, dtype=np.float32) -> np.ndarray:
    """Lift ``(n, ndim)`` positions to ``(n, 3)``, placing 2D points at ``z = 0.5``."""
    positions = np.asarray(positions, dtype=dtype).reshape(-1, ndim)
    if ndim == 3:
        return np.ascontiguousarray(positions)
    return np.concatenate([np.full((len(positions), 1), 0.5, dtype), positions], axis=1)


def boundary_cells(grid: tuple[int, ...]) -> np.ndarray:
    """Every cell on the grid's boundary (edges in 2D, the six faces in 3D), once each.

    Returns an ``(n_rays, 3)`` int32 array of ``(z, y, x)`` indices: the ray targets of the
    Bresenham method. In 2D the z index is 0. The cells come face by face (low then high side of
    axis 0, then of axis 1, ...), each face in raster order without the cells an earlier face
    took, so that consecutive rays end next to each other and walk through the same cache lines.
    The work is proportional to the boundary, not the volume; the result is cached per shape
    (read-only).
    """
    return _boundary_cells(tuple(int(n) for n in grid))


@functools.lru_cache(maxsize=16)
def _boundary_cells(grid: tuple[int, ...]) -> np.ndarray:
    faces = []
    for axis, n in enumerate(grid):
        # earlier axes' faces took their first and last index; later axes are whole
        ranges = [np.arange(1, m - 1) if a < axis else np.arange(m) for a, m in enumerate(grid)]
        for side in sorted({0, n - 1}):
            ranges[axis] = np.array([side])
            mesh = np.meshgrid(*ranges, indexing="ij")
            faces.append(np.stack([m.reshape(-1) for m in mesh], axis=1))
    cells = np.concatenate(faces).astype(np.int32)
    if len(grid) == 2:
        cells = np.concatenate([np.zeros((len(cells), 1), np.int32), cells], axis=1)
    cells = np.ascontiguousarray(cells)
    cells.flags.writeable = False
    return cells


def light_cells(positions, grid: tuple[int, ...]) -> np.ndarray:
    """The cell that holds each light, as ``(n_lights, 3)`` int32 ``(z, y, x)``."""
    grid = tuple(int(n) for n in grid)
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, len(grid))
    cells = np.floor(positions).astype(np.int64)
    cells = np.clip(cells, 0, np.array(grid) - 1).astype(np.int32)
    if len(grid) == 2:
        cells = np.concatenate([np.zeros((len(cells), 1), np.int32), cells], axis=1)
    return np.ascontiguousarray(cells)


def cell_centres(grid: tuple[int, ...]) -> np.ndarray:
    """Centres of all cells, shape ``grid + (ndim,)``, in grid coordinates."""
    axes = [np.arange(n, dtype=np.float64) + 0.5 for n in grid]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
