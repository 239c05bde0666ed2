"""2D shadow mapping (Williams 1978): hard shadows from a 1D depth map around each light.

Like :mod:`warp_mas.classic.shadow_volume`, every cell whose largest absorption channel exceeds
``occluder_threshold`` is an opaque unit square, so semi-opaque cells cast black shadows.

The depth map
-------------
The 360 degrees around a light are cut into ``resolution`` equal angular bins; bin ``k`` covers
``[-pi + k w, -pi + (k + 1) w)`` with ``w = 2 pi / resolution``, angles measured by
``atan2(dy, dx)``. Each occluder cell is rasterised **conservatively**: it writes into every bin
that its angular extent (the closed wedge between its silhouette corners; all bins when the
light is inside the cell) touches, as conservative rasterisation would. What it writes is its
depth, the distance from the light to **the cell's centre**: an occluder cell is a point sample
of the surface, as a voxel is. Each bin keeps the smallest depth written into it.

The lookup
----------
A cell centre at distance ``r`` and angle ``theta`` from the light is lit when
``r <= depth[bin(theta)] + bias``. Consequences, by design:

- The occluder cell nearest the light in a bin passes the test with ``r == depth`` for any
  ``bias >= 0``: the front face of an object is lit, as with shadow volumes.
- ``bias`` (default 0.5 cell) is the usual shadow-map depth bias: surface cells up to half a
  cell further than the nearest one in their bin stay lit (without it a wall seen at an angle
  shadows itself: shadow acne), while the cell right behind a one-cell-thick wall (a full cell
  further) stays in shadow.
- A bin covers a whole wedge, so a shadow edge snaps outwards to bin edges: at low resolution
  the shadows grow jagged, stair-stepped wedges and thin gaps close. This aliasing is the point
  of the comparison with exact shadow volumes; it shrinks as ``resolution`` grows.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..scene import Scene
from .shadow_volume import (ClassicResult, check_combine, check_scene, check_threshold, light_distance, make_result,
                            occluder_mask)


def _check_resolution(resolution) -> int:
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)):
        raise TypeError(f"resolution must be an integer number of angular bins, got {resolution!r}")
    if resolution < 1:
        raise ValueError(f"resolution must be >= 1, got {resolution!r}")
    return int(resolution)


def _check_bias(bias) -> float:
    if isinstance(bias, (bool, str)) or not isinstance(bias, (int, float, np.integer, np.floating)):
        raise TypeError(f"bias must be a number, got {bias!r}")
    value = float(bias)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"bias must be finite and >= 0, got {bias!r}")
    return value


def angle_bins(theta: np.ndarray, resolution: int) -> np.ndarray:
    """Bin index of angles ``theta`` in ``[-pi, pi]``, shape like ``theta``, in ``[0, resolution)``."""
    k = np.floor((np.asarray(theta, dtype=np.float64) + np.pi) * (resolution / (2.0 * np.pi)))
    return np.mod(k.astype(np.int64), resolution)


def depth_map(occluders: np.ndarray, light_position, resolution: int = 256) -> np.ndarray:
    """Conservatively rasterised 1D depth map of the occluder cells around one light.

    Parameters
    ----------
    occluders : ndarray of bool, shape ``(ny, nx)``
        Opaque cells (see :func:`~warp_mas.classic.shadow_volume.occluder_mask`).
    light_position : sequence of 2 float
        ``(y, x)`` in grid coordinates.
    resolution : int, optional
        Number of angular bins over 360 degrees.

    Returns
    -------
    ndarray of float64, shape ``(resolution,)``
        Per bin, the smallest distance from the light to the centre of an occluder cell whose
        angular extent touches the bin; ``inf`` where none does.
    """
    resolution = _check_resolution(resolution)
    ly, lx = (float(v) for v in light_position)
    depth = np.full(resolution, np.inf)
    cells = np.argwhere(np.asarray(occluders, dtype=bool))
    if not len(cells):
        return depth
    i = cells[:, 0].astype(np.float64)
    j = cells[:, 1].astype(np.float64)
    ry, rx = i + 0.5 - ly, j + 0.5 - lx  # towards the centre: the reference direction
    dist = np.hypot(ry, rx)
    # Angles of the four corners relative to the reference direction, in (-pi, pi]; a corner
    # at the light itself gives 0. The extent is [min, max] (a half or quarter plane when the
    # light is on the cell's boundary).
    phis = []
    for a in (0.0, 1.0):
        for b in (0.0, 1.0):
            wy, wx = i + a - ly, j + b - lx
            phis.append(np.arctan2(rx * wy - ry * wx, rx * wx + ry * wy))
    phis = np.stack(phis)
    ref = np.arctan2(ry, rx)
    lo, hi = ref + phis.min(axis=0), ref + phis.max(axis=0)
    width = 2.0 * np.pi / resolution
    first = np.floor((lo + np.pi) / width).astype(np.int64)
    count = np.floor((hi + np.pi) / width).astype(np.int64) - first + 1
    inside = (i < ly) & (ly < i + 1.0) & (j < lx) & (lx < j + 1.0)
    first = np.where(inside, 0, first)
    count = np.where(inside, resolution, np.minimum(count, resolution))
    # Scatter (bin, depth) pairs and keep the smallest depth per bin.
    pairs = int(count.sum())
    from ..memory import require

    # int64/float64 per pair: offsets, bins, depths, the sort order and the sorted copies
    require(pairs * 8 * 8, f"a shadow map of resolution = {resolution} ({pairs} bin-cell pairs)",
            "use a smaller resolution (compare --resolution)", host=True)
    offsets = np.arange(pairs) - np.repeat(np.cumsum(count) - count, count)
    bins = np.mod(np.repeat(first, count) + offsets, resolution)
    depths = np.repeat(dist, count)
    order = np.lexsort((depths, bins))
    bins, depths = bins[order], depths[order]
    head = np.concatenate([[True], bins[1:] != bins[:-1]])
    depth[bins[head]] = depths[head]
    return depth


def lookup(depth: np.ndarray, shape: tuple[int, int], light_position, bias: float = 0.5) -> np.ndarray:
    """Shadow test of every cell centre against a depth map.

    Parameters
    ----------
    depth : ndarray, shape ``(resolution,)``
        A depth map from :func:`depth_map`.
    shape : tuple of 2 int
        ``(ny, nx)``.
    light_position : sequence of 2 float
        ``(y, x)`` in grid coordinates.
    bias : float, optional
        Depth bias in cells.

    Returns
    -------
    ndarray of bool, shape ``(ny, nx)``
        True where ``r <= depth[bin(theta)] + bias``.
    """
    ny, nx = shape
    ly, lx = (float(v) for v in light_position)
    theta = np.arctan2((np.arange(ny) + 0.5 - ly)[:, None], (np.arange(nx) + 0.5 - lx)[None, :])
    r = light_distance((ny, nx), (ly, lx))
    return r <= depth[angle_bins(theta, len(depth))] + bias


def shadow_map_visibility(occluders: np.ndarray, light_position, resolution: int = 256,
                          bias: float = 0.5) -> np.ndarray:
    """Hard-shadow visibility of every cell centre from one light, by a shadow map.

    Parameters
    ----------
    occluders : ndarray of bool, shape ``(ny, nx)``
    light_position : sequence of 2 float
        ``(y, x)`` in grid coordinates.
    resolution : int, optional
        Angular bins of the depth map.
    bias : float, optional
        Depth bias in cells.

    Returns
    -------
    ndarray of bool, shape ``(ny, nx)``
        True where ``r <= depth[bin(theta)] + bias`` (see the module docstring).
    """
    bias = _check_bias(bias)
    occ = np.asarray(occluders, dtype=bool)
    return lookup(depth_map(occ, light_position, resolution), occ.shape, light_position, bias)


def shadow_map(scene: Scene, resolution: int = 256, bias: float = 0.5, combine: str = "mean",
               occluder_threshold: float = 0.0) -> ClassicResult:
    """Hard shadows of every light by 2D shadow mapping, semi-opaque cells as opaque.

    Parameters
    ----------
    scene : Scene
        A 2D scene; absorption ``(ny, nx, 3)``.
    resolution : int, optional
        Angular bins of each light's depth map over 360 degrees (``>= 1``).
    bias : float, optional
        Depth bias in cells (``>= 0``).
    combine : {"mean", "sum"}, optional
        Average the lights' hard shadings (the paper's soft shadows) or add them up.
    occluder_threshold : float, optional
        A cell is opaque when its largest absorption channel exceeds this (default 0: every
        non-empty cell).

    Returns
    -------
    ClassicResult
        ``shading`` ``(ny, nx, 3)`` and ``per_light`` ``(n_lights, ny, nx, 3)`` float32, where
        each light gives ``intensity * color * falloff(r)`` on lit cells and 0 elsewhere;
        ``visibility`` ``(n_lights, ny, nx)`` bool; ``depth`` ``(n_lights, resolution)``
        (``inf`` where no occluder); ``method="shadow_map"``, ``blackboard=None``; ``stats``
        holds ``seconds``, ``occluders``, ``resolution`` and ``bias``.

    Raises
    ------
    ValueError
        For a 3D scene, ``resolution < 1``, a negative bias, an unknown ``combine`` or a
        threshold outside ``[0, 1]``.
    TypeError
        For a non-integer ``resolution`` or a non-numeric ``bias``.
    """
    scene = check_scene(scene)
    resolution = _check_resolution(resolution)
    bias = _check_bias(bias)
    combine = check_combine(combine)
    threshold = check_threshold(occluder_threshold)
    start = time.perf_counter()
    occ = occluder_mask(scene.absorption, threshold)
    depth = np.stack([depth_map(occ, light.position, resolution) for light in scene.lights])
    visibility = np.stack([lookup(d, scene.shape, light.position, bias) for d, light in zip(depth, scene.lights)])
    stats = {"occluders": int(occ.sum()), "resolution": resolution, "bias": bias}
    result = make_result(scene, visibility, "shadow_map", combine, stats, depth=depth)
    result.stats["seconds"] = time.perf_counter() - start
    return result
