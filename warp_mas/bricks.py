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
