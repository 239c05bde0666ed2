"""How far empty space reaches around each brick of cells: what the exact march jumps across.

The grid is cut into bricks of ``16**3`` cells (``kernels.exact.BRICK_SIZE``; a 2D grid's
single z layer is one brick thick). For each brick, :func:`brick_distance` gives the Chebyshev
distance, in bricks, to the nearest brick that holds any absorption: 0 for such a brick, ``k``
when every brick within ``k - 1`` of it is empty. The march (``kernels.exact.optical_depth``)
then crosses the whole cube of ``2k - 1`` bricks around the brick it enters in one jump
(``walk.step_jump``), where a field of empty / not empty lets it cross one brick at a time.

A jump lands on the very floats the cell-by-cell walk reaches (every crossing comes from its
plane index), so the field changes only how many iterations a segment takes, never its result.
On the 2D 512^2 benchmark room (one light) it cut the march's iterations from 6.1 M to 3.4 M and
its jumps from 1.95 M to 0.64 M. With the march reading the field only on entering a brick, the
exact gather on one thread, against the one-brick jumps before (separate processes, alternated,
same records): 2D 512^2 2.2x faster (0.14 s to 0.063 s), 1024^2 3.5x (1.2 s to 0.34 s), 3D
64^3 1.2-1.3x, 128^3 1.2-1.3x (1.0 s to 0.8 s: its glass ball and box leave less empty space).
"""

from __future__ import annotations

import numpy as np

from .kernels.exact import BRICK_SIZE

#: The largest distance stored (a ``uint8``): beyond it the cube is just not grown further.
MAX_DISTANCE = 255


def brick_distance(occupied: np.ndarray) -> np.ndarray:
    """For a grid of bricks (``occupied``: True where a brick holds absorption, any shape), the
    Chebyshev distance in bricks from each brick to the nearest occupied one, as ``uint8``: 0 on
    an occupied brick, capped at :data:`MAX_DISTANCE` (also where no brick is occupied).

    Grown one brick a step: a brick is within ``k`` of an occupied brick when it is within one
    (along every axis, a cube) of a brick within ``k - 1``. The cube's dilation separates into
    one shift per axis."""
    covered = np.asarray(occupied, dtype=bool).copy()
    distance = np.full(covered.shape, MAX_DISTANCE, dtype=np.uint8)
    distance[covered] = 0
    for k in range(1, MAX_DISTANCE):
        if covered.all() or not covered.any():
            break
        grown = covered.copy()
        for axis in range(grown.ndim):
            if grown.shape[axis] < 2:
                continue
            along = np.moveaxis(grown, axis, 0)  # a view: writes go to ``grown``
            before = along.copy()
            along[1:] |= before[:-1]
            along[:-1] |= before[1:]
        distance[grown & ~covered] = k
        covered = grown
    return distance


def absorbs(values: np.ndarray) -> np.ndarray:
    """Per cell of ``(..., 3)`` values, whether any channel is above 0 (three comparisons:
    ``np.any(values > 0, axis=-1)``, a reduction along a trailing axis of 3, took 5x as long)."""
    return (values[..., 0] > 0) | (values[..., 1] > 0) | (values[..., 2] > 0)


def brick_occupancy(values: np.ndarray, shape3, threads: int = 1) -> np.ndarray:
    """Per brick, whether any of its cells has a channel above 0, for a field of ``(n_cells, 3)``
    (or ``shape3 + (3,)``) values: the ``(nz, ny, nx)`` bricks' grid as bool. Each row of bricks
    along x is a piece of its own, on up to ``threads`` threads (NumPy releases the GIL; one more
    per ``GRAIN["bytes"]``), and writes only its own bricks. On one thread it takes a third to a
    half of the time of ``kernels.exact.mark_bricks`` (3D 128^3: 6.7 ms against 21 ms; 256^3:
    40 ms against 79 ms)."""
    from .threads import run_pieces, threads_for

    shape3 = tuple(int(n) for n in shape3)
    grid = np.asarray(values).reshape(shape3 + (3,))
    nb = tuple(-(-n // BRICK_SIZE) for n in shape3)
    out = np.zeros(nb, dtype=bool)
    starts_x = np.arange(0, shape3[2], BRICK_SIZE)

    def row(_worker, k):
        bz, by = divmod(k, nb[1])
        cells = absorbs(grid[bz * BRICK_SIZE:(bz + 1) * BRICK_SIZE, by * BRICK_SIZE:(by + 1) * BRICK_SIZE])
        out[bz, by] = np.logical_or.reduceat(cells.any(axis=(0, 1)), starts_x)

    run_pieces(nb[0] * nb[1], row, threads_for(grid.nbytes, "bytes", max(1, int(threads))))
    return out
