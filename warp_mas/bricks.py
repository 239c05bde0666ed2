"""How far empty space reaches ahead of each brick of cells: what the exact march jumps across.

The grid is cut into bricks of ``16**3`` cells (``kernels.exact.BRICK_SIZE``; a 2D grid's
single z layer is one brick thick). A segment moves one way along each axis, so what matters
to it is the empty space ahead. For each of the 8 octants of travel (the signs of the steps
along z, y, x) and each brick, :func:`forward_reach` gives the side ``k`` of the largest cube
of bricks starting at that brick and reaching ``k - 1`` bricks ahead along each axis in that
octant, all empty (bricks beyond the grid count as empty): a power of two up to 128, 0 for a
brick that absorbs. Entering an empty brick, the march (``kernels.exact.optical_depth``) crosses
that whole cube in one jump (``walk.step_jump``), where a field of empty / not empty lets it
cross one brick at a time.

A jump lands on the very floats the cell-by-cell walk reaches (every crossing comes from its
plane index), so the field changes only how many iterations a segment takes, never its result.
Measured on one thread, the exact gather (same records): with jumps across the symmetric cube of
empty bricks around a brick (the distance to the nearest absorbing one) instead of one brick a
jump, 2D 512^2 2.2x faster (0.14 s to 0.063 s; iterations 6.1 M to 3.4 M), 1024^2 3.5x (1.2 s to
0.34 s), 3D 128^3 1.2-1.3x; reaching ahead only (this field) another 1.07x at 512^2, 1.18x at
1024^2 and 1.12x at 128^3. Powers of two make the field cheap (one doubling per step, under
1 ms at 1024^2 where growing the cubes one brick a step took 6.5 ms) and give at least half the
largest cube.
"""

from __future__ import annotations

import numpy as np

from .kernels.exact import BRICK_SIZE

#: The largest cube side stored (a power of two that fits a ``uint8``).
MAX_REACH = 128


def octant_signs(octant: int) -> tuple[int, int, int]:
    """The step signs along (z, y, x) of an octant index: bit 4 for z, 2 for y, 1 for x set
    where the steps are negative (as ``kernels.exact.optical_depth`` picks its octant)."""
    return tuple(-1 if octant & bit else 1 for bit in (4, 2, 1))


def forward_reach(occupied: np.ndarray) -> np.ndarray:
    """For a ``(nz, ny, nx)`` grid of bricks (``occupied``: True where a brick holds absorption),
    the ``(8, nz, ny, nx)`` uint8 field of :data:`octant_signs` octants: per brick, the largest
    power of two ``k <= MAX_REACH`` such that every brick ``b + sign * j``, ``j`` in
    ``[0, k - 1]^3``, inside the grid is empty; 0 on an occupied brick.

    By doubling: a cube of side ``2k`` is the union of the 8 cubes of side ``k`` at offsets
    ``sign * k * e``, ``e`` in ``{0, 1}^3``, and that union separates into one shift per axis."""
    occupied = np.asarray(occupied, dtype=bool)
    if occupied.ndim != 3:
        raise ValueError(f"occupied must be a 3D grid of bricks, got shape {occupied.shape}")
    out = np.zeros((8,) + occupied.shape, dtype=np.uint8)
    flat = occupied.shape[0] == 1  # a 2D grid: the z sign changes nothing
    for octant in range(4 if flat else 8):
        signs = octant_signs(octant)
        reach = out[octant]
        empty = ~occupied
        k = 1
        while True:
            reach[empty] = k
            if k >= min(MAX_REACH, max(occupied.shape)) or not empty.any():
                break
            for axis in range(3):
                if k >= occupied.shape[axis]:
                    continue  # the shifted cubes lie beyond the grid: empty
                along = np.moveaxis(empty, axis, 0)  # a view: the AND writes into ``empty``
                if signs[axis] > 0:
                    along[:-k] &= along[k:]
                else:
                    along[k:] &= along[:-k]
            k *= 2
    if flat:
        out[4:] = out[:4]
    return out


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
