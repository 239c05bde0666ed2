"""An independent float64 oracle of ``method="exact"`` for the tests.

Written from the definition only (CONVENTIONS: ``T = prod (1 - a) ** l`` over the pieces of the
straight segment light -> cell centre), with none of the package's code: every segment is cut
at every grid plane it crosses (all planes at once, sorted, no stepping), each piece is given to
the cell that holds its midpoint, and the optical depth is summed in float64. Opaque cells are
kept apart: their summed piece length per channel is returned, so a test can tell "crosses an
opaque cell" (length > 0) from "touches it at an edge or corner" (length exactly 0; lattice
inputs make coincident crossings exactly equal in float64).
"""

import numpy as np


def lift(grid_shape, positions):
    """2D ``(ny, nx)`` grids and ``(y, x)`` points as one-layer 3D ones (points at ``z = 0.5``)."""
    positions = np.asarray(positions, np.float64)
    if len(grid_shape) == 3:
        return tuple(grid_shape), positions
    z = np.full(positions.shape[:-1] + (1,), 0.5)
    return (1,) + tuple(grid_shape), np.concatenate([z, positions], axis=-1)


def transmittance_terms(absorption, light, cells):
    """Optical depth and opaque length of the segments from ``light`` to the centres of ``cells``.

    Parameters
    ----------
    absorption : ndarray, ``(ny, nx, 3)`` or ``(nz, ny, nx, 3)``
    light : sequence of float, a point in grid coordinates (array-axis order)
    cells : int ndarray ``(m, ndim)``

    Returns
    -------
    tau : ``(m, 3)`` float64, the optical depth through the non-opaque cells
    opaque_length : ``(m, 3)`` float64, the summed length inside cells with ``a == 1``
    """
    a = np.asarray(absorption, np.float64)
    grid = a.shape[:-1]
    shape, p = lift(grid, np.asarray(light, np.float64)[None])
    _, q = lift(grid, np.asarray(cells, np.float64).reshape(-1, len(grid)) + 0.5)
    a = a.reshape(shape + (3,))
    p = p[0]
    d = q - p
    m = len(q)
    ts = [np.zeros((m, 1)), np.ones((m, 1))]
    for axis in range(3):
        planes = np.arange(shape[axis] + 1, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (planes[None, :] - p[axis]) / d[:, axis:axis + 1]
        t = np.where((t > 0.0) & (t < 1.0) & np.isfinite(t), t, 1.0)
        ts.append(t)
    t = np.sort(np.concatenate(ts, axis=1), axis=1)
    length = np.diff(t, axis=1) * np.linalg.norm(d, axis=1)[:, None]
    mid = 0.5 * (t[:, 1:] + t[:, :-1])
    points = p[None, None, :] + mid[..., None] * d[:, None, :]
    idx = [np.clip(np.floor(points[..., i]).astype(np.int64), 0, shape[i] - 1) for i in range(3)]
    cell_a = a[idx[0], idx[1], idx[2]]  # (m, pieces, 3)
    opaque = cell_a >= 1.0
    with np.errstate(divide="ignore"):
        sigma = np.where(opaque, 0.0, -np.log1p(-np.where(opaque, 0.0, cell_a)))
    tau = np.einsum("mk,mkc->mc", length, sigma)
    opaque_length = np.einsum("mk,mkc->mc", length, opaque.astype(np.float64))
    return tau, opaque_length
