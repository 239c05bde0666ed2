"""The same Bresenham propagation written as plain vectorised NumPy.

This is what a user would write without Warp: every ray of every light advances one step per
iteration, as arrays; the deposits are gathered and summed once with ``np.bincount``. It is the
baseline of ``benchmarks/run.py`` and, computed in float64, the finite-difference oracle of the
gradient tests. It follows exactly the traversal of ``warp_mas.kernels.bresenham``.
"""

from __future__ import annotations

import numpy as np

from .reference.geometry import boundary_cells, light_cell


def bresenham_blackboard(absorption: np.ndarray, light_positions: np.ndarray, dtype=np.float64):
    """Propagate every light's rays and return the blackboard sums.

    Parameters
    ----------
    absorption : ndarray, shape ``grid + (3,)``
        Absorption per cell length, 2D or 3D.
    light_positions : ndarray, shape ``(n_lights, ndim)``
        Light positions in grid coordinates.
    dtype : numpy dtype, optional
        Floating type of the transmittance arithmetic.

    Returns
    -------
    transmittance_sum : ndarray, shape ``(n_lights,) + grid + (3,)``
    ray_count : ndarray of int64, shape ``(n_lights,) + grid``
    steps : int
        Cells visited over all rays (the work done).
    """
    absorption = np.asarray(absorption)
    grid = absorption.shape[:-1]
    shape3 = (1,) * (3 - len(grid)) + tuple(grid)
    n_cells = int(np.prod(grid))
    transmission = (np.asarray(1, dtype) - absorption.astype(dtype)).reshape(n_cells, 3)
    ends = boundary_cells(grid)  # (R, 3) int
    starts = np.array([light_cell(p, grid) for p in np.asarray(light_positions).reshape(-1, len(grid))],
                      np.int64).reshape(-1, 3)  # (L, 3) int
    n_lights = len(starts)
    tsum = np.zeros((n_lights, n_cells, 3), dtype)
    count = np.zeros((n_lights, n_cells), np.int64)
    total_steps = 0
    for light, start in enumerate(starts):
        delta = ends - start
        d = np.abs(delta)
        s = np.sign(delta)
        n = d.max(axis=1)
        err = 2 * d - n[:, None]
        pos = np.repeat(start[None, :], len(ends), axis=0)
        t = np.ones((len(ends), 3), dtype)
        alive = np.arange(len(ends))
        cells_out, values_out = [], []
        for step in range(int(n.max()) + 1):
            c = (pos[:, 0] * shape3[1] + pos[:, 1]) * shape3[2] + pos[:, 2]
            t = t * transmission[c]
            cells_out.append(c)
            values_out.append(t)
            keep = (step < n[alive]) & np.any(t != 0, axis=1)
            alive, pos, err, t = alive[keep], pos[keep], err[keep], t[keep]
            if not len(alive):
                break
            dd, ss, nn = d[alive], s[alive], n[alive][:, None]
            move = err > 0
            pos = pos + np.where(move, ss, 0)
            err = err - np.where(move, 2 * nn, 0) + 2 * dd
        cells = np.concatenate(cells_out)
        values = np.concatenate(values_out)
        total_steps += len(cells)
        count[light] = np.bincount(cells, minlength=n_cells)
        for ch in range(3):
            tsum[light, :, ch] = np.bincount(cells, weights=values[:, ch], minlength=n_cells)
    return tsum.reshape((n_lights,) + tuple(grid) + (3,)), count.reshape((n_lights,) + tuple(grid)), total_steps
