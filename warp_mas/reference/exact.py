"""Exact-length propagation in float64 NumPy: the finite-difference oracle of ``method="exact"``.

Written independently of the Warp kernel: every segment (light -> sub-cell sample) is cut at all
the grid planes it crosses, each piece is assigned to the cell holding its midpoint, and the
optical depth is ``sum sigma_cell * length``. No bounding box, no incremental stepping. The
piece lengths of all segments are kept as a dense matrix, so that perturbing the absorption
(finite differences) costs one matrix product. Small grids only.

The sub-cell sample points are those of ``warp_mas.kernels.exact.sample_point``, computed with
the same float32 arithmetic.
"""

from __future__ import annotations

import numpy as np

from .geometry import lifted_shape as volume_shape

_R2 = (np.float32(0.7548776662466927), np.float32(0.5698402909980532), np.float32(0.4301597090019468))
_M32 = 0xFFFFFFFF


def hash_unit(x: int, salt: int) -> np.float32:
    """``warp_mas.kernels.exact.hash_unit`` in Python integers (uint32 wrap-around)."""
    h = (x * 747796405 + 1013904223 + salt * 277803737) & _M32
    h = (((h >> (((h >> 28) + 4) & _M32)) ^ h) * 277803737) & _M32
    h = (h >> 22) ^ h
    return np.float32(h >> 8) / np.float32(16777216.0)


def sample_points(cell: tuple[int, int, int], cell_id: int, samples: int, jitter) -> np.ndarray:
    """The ``samples`` sample points of a cell, ``(samples, 3)`` float64 (lifted coordinates)."""
    base = np.array(cell, np.float32) + np.float32(0.5)
    if samples == 1:
        return base.astype(np.float64)[None]
    jitter = np.asarray(jitter, np.float32)
    hashes = [hash_unit(cell_id, salt) for salt in (1, 2, 3)]
    out = []
    for j in range(samples):
        u = np.array([np.fmod(np.float32(0.5) + np.float32(j) * _R2[i] + hashes[i], np.float32(1.0))
                      for i in range(3)], np.float32)
        out.append(base + (u - np.float32(0.5)) * jitter)
    return np.array(out, np.float32).astype(np.float64)


def segment_pieces(p: np.ndarray, q: np.ndarray, shape3) -> list[tuple[int, float]]:
    """``(flat cell index, length)`` of every piece of the segment ``p -> q`` inside the grid."""
    p = np.asarray(p, np.float64)
    q = np.asarray(q, np.float64)
    d = q - p
    length = float(np.linalg.norm(d))
    ts = [0.0, 1.0]
    for i in range(3):
        if d[i] != 0.0:
            lo, hi = sorted((p[i], q[i]))
            for v in range(int(np.floor(lo)) + 1, int(np.ceil(hi))):
                t = (v - p[i]) / d[i]
                if 0.0 < t < 1.0:
                    ts.append(t)
    ts = np.unique(ts)
    pieces = []
    for t0, t1 in zip(ts[:-1], ts[1:]):
        mid = p + d * (0.5 * (t0 + t1))
        cell = np.floor(mid).astype(np.int64)
        if np.any(cell < 0) or np.any(cell >= np.array(shape3)):
            continue
        pieces.append((int((cell[0] * shape3[1] + cell[1]) * shape3[2] + cell[2]), float((t1 - t0) * length)))
    return pieces


class ExactReference:
    """Geometry of every segment of a scene, and its shading as a function of the inputs.

    Parameters
    ----------
    grid : tuple of int
        ``(ny, nx)`` or ``(nz, ny, nx)``.
    positions : array_like, ``(n_lights, ndim)``
        Light positions (float64, grid coordinates).
    samples : int
        Sub-cell samples per cell.
    """

    def __init__(self, grid, positions, samples: int = 1):
        self.grid = tuple(int(n) for n in grid)
        self.ndim = len(self.grid)
        self.shape3 = volume_shape(self.grid)
        self.n_cells = int(np.prod(self.grid))
        self.samples = int(samples)
        positions = np.asarray(positions, np.float64).reshape(-1, self.ndim)
        self.positions3 = positions.copy() if self.ndim == 3 else np.concatenate(
            [np.full((len(positions), 1), 0.5), positions], axis=1)
        self.n_lights = len(positions)
        jitter = (0.0 if self.ndim == 2 else 1.0, 1.0, 1.0)
        cells = np.stack(np.unravel_index(np.arange(self.n_cells), self.shape3), axis=1)
        self.centres = cells + 0.5
        # lengths[l, c, j, k]: length of sample j's segment (light l -> cell c) inside cell k
        self.lengths = np.zeros((self.n_lights, self.n_cells, self.samples, self.n_cells))
        for l, p in enumerate(self.positions3):
            for c, cell in enumerate(cells):
                for j, q in enumerate(sample_points(tuple(int(v) for v in cell), c, self.samples, jitter)):
                    for k, piece in segment_pieces(p, q, self.shape3):
                        self.lengths[l, c, j, k] += piece

    def falloff(self, code: str) -> np.ndarray:
        """Falloff of every light at every cell centre, ``(n_lights, n_cells)``."""
        r = np.linalg.norm(self.centres[None] - self.positions3[:, None], axis=-1)
        r = np.maximum(r, 0.5)
        return {"none": np.ones_like(r), "inverse": 1.0 / r, "inverse_square": 1.0 / r ** 2}[code]

    def shade(self, absorption, intensity, color, falloff="none", combine: str = "mean"):
        """``(shading, per_light)`` in float64, shapes ``grid + (3,)`` and ``(n_lights,) + grid + (3,)``.

        ``falloff`` is one name for all lights or a list of names, one per light.
        """
        a = np.asarray(absorption, np.float64).reshape(self.n_cells, 3)
        with np.errstate(divide="ignore"):
            sigma = -np.log1p(-a)
        tau = np.einsum("lcjk,kh->lcjh", self.lengths, np.where(np.isinf(sigma), 0.0, sigma))
        opaque = np.einsum("lcjk,kh->lcjh", self.lengths, np.isinf(sigma).astype(np.float64)) > 0
        trans = np.where(opaque, 0.0, np.exp(-tau)).mean(axis=2)  # (L, C, 3)
        falloffs = [falloff] * self.n_lights if isinstance(falloff, str) else list(falloff)
        f = np.stack([self.falloff(code)[l] for l, code in enumerate(falloffs)])
        radiance = np.asarray(color, np.float64) * np.asarray(intensity, np.float64)[:, None]
        per_light = radiance[:, None, :] * f[..., None] * trans
        weight = 1.0 / self.n_lights if combine == "mean" else 1.0
        shading = per_light.sum(axis=0) * weight
        return shading.reshape(self.grid + (3,)), per_light.reshape((self.n_lights,) + self.grid + (3,))


def exact_shading(absorption, positions, intensity, color, falloff="none", combine="mean", samples=1):
    """One-shot ``(shading, per_light)`` of the exact method, float64 (small grids only)."""
    absorption = np.asarray(absorption)
    ref = ExactReference(absorption.shape[:-1], positions, samples)
    return ref.shade(absorption, intensity, color, falloff, combine)


__all__ = ["ExactReference", "exact_shading", "hash_unit", "sample_points", "segment_pieces"]
