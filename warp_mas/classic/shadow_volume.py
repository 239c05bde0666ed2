"""2D shadow volumes (Crow 1977): exact, object-precision hard shadows of opaque cells.

The classic methods know only opaque and empty space, so every cell whose largest absorption
channel exceeds ``occluder_threshold`` (default 0: any non-empty cell) is an opaque unit square;
semi-opaque cells cast black shadows, as in figures 13 and 14 of the paper.

Visibility rule (shared with :mod:`warp_mas.classic.shadow_map`)
-----------------------------------------------------------------
A cell is lit by a light when the straight segment from the light to the cell's centre meets
the interior of **no occluder cell other than the cell itself**. For an empty cell this is plain
line of sight. For an occluder cell it means that the cell's front face is lit: the segment
enters the cell through a face that borders empty space, so the surface cells an observer at the
light would see are lit and the cells inside an object, or behind its front, are in shadow.
The cell that holds the light is always lit. Interiors are open squares: a segment that only
touches a corner of an occluder (a silhouette ray) is not blocked.

How it is computed
------------------
The shadow of one occluder square ``S = [i, i+1] x [j, j+1]`` seen from a light ``L`` outside
it is the open wedge between the two silhouette rays through its extreme corners, cut by the
square's front faces: a cell centre ``c`` is blocked by ``S`` when ``c - L`` lies strictly inside
the wedge (two cross products) and ``c`` lies beyond every front face of ``S`` (``c_y > i`` when
``L_y <= i``, ``c_y < i + 1`` when ``L_y >= i + 1``, the same along x). When the closed square
holds the light the wedge is dropped and only the face conditions remain. With cell centres at
half-integers and corners at integers these tests are exact in float64 for lights at
dyadic positions (such as ``k + 0.5``), and accurate to rounding elsewhere.

Only occluders that a ray can enter first are tested: those with an empty 8-neighbour, and
those whose closed square holds the light. Cell centres are sorted by angle around the light, so
each occluder's wedge selects one contiguous run of candidate cells (two where it crosses the
``-pi`` cut), and the exact test runs on those (occluder, cell) pairs only, in chunks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..result import Result
from ..scene import Scene

COMBINES = ("mean", "sum")

# Silhouette corners of a unit square, as (dy, dx) offsets from its corner (i, j), indexed by
# where the light lies: (sy + 1) * 3 + (sx + 1), with sy = -1 above (L_y < i), +1 below
# (L_y > i + 1), 0 within the closed slab; sx likewise along x. Entry 4 (light in the square)
# is unused.
_SILHOUETTE = np.array([
    [(0, 1), (1, 0)],  # sy=-1, sx=-1
    [(0, 0), (0, 1)],  # sy=-1, sx=0
    [(0, 0), (1, 1)],  # sy=-1, sx=+1
    [(0, 0), (1, 0)],  # sy=0,  sx=-1
    [(0, 0), (0, 0)],  # sy=0,  sx=0 (unused)
    [(0, 1), (1, 1)],  # sy=0,  sx=+1
    [(0, 0), (1, 1)],  # sy=+1, sx=-1
    [(1, 0), (1, 1)],  # sy=+1, sx=0
    [(0, 1), (1, 0)],  # sy=+1, sx=+1
], dtype=np.float64)

#: Upper bound on (occluder, cell) pairs tested at once; bounds the working memory.
MAX_PAIRS = 1 << 22


# ----------------------------------------------------------------------------------------------
# Shared by shadow_map and shadow_volume
# ----------------------------------------------------------------------------------------------

def check_scene(scene) -> Scene:
    """Return ``scene`` if it is a 2D :class:`~warp_mas.scene.Scene`, else raise.

    Raises
    ------
    TypeError
        If ``scene`` is not a Scene.
    ValueError
        If the scene is not 2D.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a warp_mas.Scene, got {type(scene).__name__}")
    if scene.ndim != 2:
        raise ValueError(f"scene must be 2D (absorption of shape (ny, nx, 3)) for the classic "
                         f"methods, got a {scene.ndim}D scene with shape {scene.shape}")
    return scene


def check_combine(combine) -> str:
    """Return ``combine`` if it is ``"mean"`` or ``"sum"``, else raise ValueError naming it."""
    if not isinstance(combine, str) or combine not in COMBINES:
        raise ValueError(f"combine must be one of {COMBINES}, got {combine!r}")
    return combine


def check_threshold(occluder_threshold) -> float:
    """Return ``occluder_threshold`` as a float in ``[0, 1]``, else raise naming it."""
    if isinstance(occluder_threshold, (bool, str)) or not isinstance(
            occluder_threshold, (int, float, np.integer, np.floating)):
        raise TypeError(f"occluder_threshold must be a number, got {occluder_threshold!r}")
    value = float(occluder_threshold)
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"occluder_threshold must be in [0, 1], got {occluder_threshold!r}")
    return value


def occluder_mask(absorption: np.ndarray, occluder_threshold: float = 0.0) -> np.ndarray:
    """Cells the classic methods treat as opaque.

    Parameters
    ----------
    absorption : ndarray, shape ``(ny, nx, 3)``
        Absorption per cell length.
    occluder_threshold : float, optional
        A cell is an occluder when its largest channel exceeds this value.

    Returns
    -------
    ndarray of bool, shape ``(ny, nx)``
    """
    return np.asarray(absorption).max(axis=-1) > occluder_threshold


def falloff_factor(distance: np.ndarray, falloff: str) -> np.ndarray:
    """Distance attenuation: 1, ``1/max(r, 0.5)`` or ``1/max(r, 0.5)**2``.

    Parameters
    ----------
    distance : ndarray
        Distance ``r`` from the light to each cell centre, in cells.
    falloff : {"none", "inverse", "inverse_square"}

    Returns
    -------
    ndarray of float64, shaped like ``distance``.
    """
    r = np.maximum(np.asarray(distance, dtype=np.float64), 0.5)
    if falloff == "none":
        return np.ones_like(r)
    if falloff == "inverse":
        return 1.0 / r
    if falloff == "inverse_square":
        return 1.0 / (r * r)
    raise ValueError(f"falloff must be one of ('none', 'inverse', 'inverse_square'), got {falloff!r}")


def light_distance(shape: tuple[int, int], light_position) -> np.ndarray:
    """Distance from ``light_position`` ``(y, x)`` to every cell centre, shape ``(ny, nx)``."""
    ny, nx = shape
    ly, lx = (float(v) for v in light_position)
    dy = (np.arange(ny, dtype=np.float64) + 0.5 - ly)[:, None]
    dx = (np.arange(nx, dtype=np.float64) + 0.5 - lx)[None, :]
    return np.hypot(dy, dx)


def shade(scene: Scene, visibility: np.ndarray, combine: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-light hard shading ``intensity * color * falloff(r) * visibility``, and its combination.

    Parameters
    ----------
    scene : Scene
        A 2D scene.
    visibility : ndarray of bool, shape ``(n_lights, ny, nx)``
    combine : {"mean", "sum"}

    Returns
    -------
    shading : ndarray of float32, shape ``(ny, nx, 3)``
    per_light : ndarray of float32, shape ``(n_lights, ny, nx, 3)``
    """
    per_light = np.empty(visibility.shape + (3,), dtype=np.float32)
    for k, light in enumerate(scene.lights):
        weight = light.intensity * falloff_factor(light_distance(scene.shape, light.position), light.falloff)
        weight = np.where(visibility[k], weight, 0.0)
        per_light[k] = (weight[..., None] * np.asarray(light.color, dtype=np.float64)).astype(np.float32)
    shading = per_light.mean(axis=0) if combine == "mean" else per_light.sum(axis=0)
    return shading.astype(np.float32), per_light


@dataclass
class ClassicResult(Result):
    """A :class:`~warp_mas.result.Result` of a classic method (``blackboard`` is None).

    Attributes
    ----------
    visibility : ndarray of bool, shape ``(n_lights, ny, nx)``
        Which cells each light reaches.
    depth : ndarray of float64, shape ``(n_lights, resolution)``, or None
        The shadow maps (``inf`` where no occluder); None for shadow volumes.
    """

    visibility: np.ndarray | None = None
    depth: np.ndarray | None = None


def make_result(scene: Scene, visibility: np.ndarray, method: str, combine: str, stats: dict,
                depth: np.ndarray | None = None) -> ClassicResult:
    """Shade ``visibility`` and wrap it as a :class:`ClassicResult`."""
    shading, per_light = shade(scene, visibility, combine)
    return ClassicResult(shading=shading, per_light=per_light, blackboard=None, method=method,
                         combine=combine, lights=list(scene.lights), voxel_size=scene.voxel_size,
                         origin=tuple(scene.origin), name=scene.name, samples=1, stats=stats,
                         visibility=visibility, depth=depth)


# ----------------------------------------------------------------------------------------------
# Shadow volumes
# ----------------------------------------------------------------------------------------------

def _front_face_ok(c, lo, light):
    """Whether cell-centre coordinates ``c`` lie beyond the front face(s) of ``[lo, lo + 1]``
    along one axis, for a light at coordinate ``light`` on that axis."""
    return np.where(light <= lo, c > lo, np.where(light >= lo + 1.0, c < lo + 1.0, True))


def first_hit_candidates(occluders: np.ndarray, light_position) -> np.ndarray:
    """Occluder cells a ray from the light can enter before any other occluder.

    Those with an empty 8-neighbour (outside the grid counts as filled: no ray comes from
    there), and those whose closed square holds the light.

    Parameters
    ----------
    occluders : ndarray of bool, shape ``(ny, nx)``
    light_position : sequence of 2 float
        ``(y, x)`` in grid coordinates.

    Returns
    -------
    ndarray of int64, shape ``(n, 2)``: ``(i, j)`` indices.
    """
    occ = np.asarray(occluders, dtype=bool)
    ny, nx = occ.shape
    padded = np.pad(occ, 1, constant_values=True)
    surrounded = np.ones_like(occ)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                surrounded &= padded[1 + di:1 + di + ny, 1 + dj:1 + dj + nx]
    keep = occ & ~surrounded
    ly, lx = (float(v) for v in light_position)
    rows = np.arange(max(0, math.ceil(ly) - 1), min(ny, math.floor(ly) + 1))
    cols = np.arange(max(0, math.ceil(lx) - 1), min(nx, math.floor(lx) + 1))
    keep[np.ix_(rows, cols)] |= occ[np.ix_(rows, cols)]
    return np.argwhere(keep)


def shadow_volume_visibility(occluders: np.ndarray, light_position, max_pairs: int = MAX_PAIRS) -> np.ndarray:
    """Exact hard-shadow visibility of every cell centre from one point light.

    Parameters
    ----------
    occluders : ndarray of bool, shape ``(ny, nx)``
        Opaque cells (see :func:`occluder_mask`).
    light_position : sequence of 2 float
        ``(y, x)`` in grid coordinates.
    max_pairs : int, optional
        Most (occluder, cell) pairs tested at once.

    Returns
    -------
    ndarray of bool, shape ``(ny, nx)``
        True where the segment from the light to the cell centre meets the interior of no
        occluder cell other than the cell itself (see the module docstring).
    """
    occ = np.asarray(occluders, dtype=bool)
    ny, nx = occ.shape
    ly, lx = (float(v) for v in light_position)
    lit = np.ones(ny * nx, dtype=bool)
    squares = first_hit_candidates(occ, (ly, lx))
    if not len(squares):
        return lit.reshape(ny, nx)

    cy = np.repeat(np.arange(ny, dtype=np.float64) + 0.5, nx)
    cx = np.tile(np.arange(nx, dtype=np.float64) + 0.5, ny)
    si = squares[:, 0].astype(np.float64)
    sj = squares[:, 1].astype(np.float64)
    flat = squares[:, 0] * nx + squares[:, 1]
    holds = (si <= ly) & (ly <= si + 1.0) & (sj <= lx) & (lx <= sj + 1.0)

    # Squares whose closed cell holds the light: only the face conditions apply.
    for k in np.flatnonzero(holds):
        blocked = _front_face_ok(cy, si[k], ly) & _front_face_ok(cx, sj[k], lx)
        blocked[flat[k]] = False
        lit &= ~blocked

    si, sj, flat = si[~holds], sj[~holds], flat[~holds]
    if not len(si):
        return lit.reshape(ny, nx)
    sy = np.where(ly < si, -1, np.where(ly > si + 1.0, 1, 0))
    sx = np.where(lx < sj, -1, np.where(lx > sj + 1.0, 1, 0))
    corners = _SILHOUETTE[(sy + 1) * 3 + (sx + 1)]  # (n, 2 corners, (dy, dx))
    uy, ux = si + corners[:, 0, 0] - ly, sj + corners[:, 0, 1] - lx
    vy, vx = si + corners[:, 1, 0] - ly, sj + corners[:, 1, 1] - lx
    orient = np.sign(ux * vy - uy * vx)  # never 0: the light is outside the closed square

    # Angular runs: the wedge from u to v (counter-clockwise when orient > 0), under pi wide.
    th_u, th_v = np.arctan2(uy, ux), np.arctan2(vy, vx)
    lo = np.where(orient > 0, th_u, th_v)
    hi = np.where(orient > 0, th_v, th_u)
    hi = np.where(hi < lo, hi + 2.0 * np.pi, hi)
    theta = np.arctan2(cy - ly, cx - lx)
    order = np.argsort(theta, kind="stable")
    theta_sorted = theta[order]
    eps = 1e-9
    # Each wedge is one run [lo, min(hi, pi)], plus [-pi, hi - 2 pi] where it crosses the cut.
    wraps = hi > np.pi
    starts = np.concatenate([np.searchsorted(theta_sorted, lo - eps, "left"), np.zeros(len(lo), np.int64)])
    stops = np.concatenate([np.searchsorted(theta_sorted, np.minimum(hi, np.pi) + eps, "right"),
                            np.where(wraps, np.searchsorted(theta_sorted, hi - 2.0 * np.pi + eps, "right"), 0)])
    owner = np.concatenate([np.arange(len(si)), np.arange(len(si))])
    lengths = np.maximum(stops - starts, 0)

    # Test the (occluder, cell) pairs in chunks of about max_pairs.
    first = np.cumsum(lengths) - lengths
    group = first // max(int(max_pairs), 1)
    edges = np.concatenate([[0], np.flatnonzero(np.diff(group)) + 1, [len(lengths)]])
    for begin, end in zip(edges[:-1], edges[1:]):
        rows = slice(int(begin), int(end))
        n_pairs = int(lengths[rows].sum())
        if n_pairs == 0:
            continue
        s = np.repeat(owner[rows], lengths[rows])
        offset = np.repeat(starts[rows] - (first[rows] - first[begin]), lengths[rows])
        cell = order[np.arange(n_pairs) + offset]
        dy, dx = cy[cell] - ly, cx[cell] - lx
        inside = ((orient[s] * (ux[s] * dy - uy[s] * dx) > 0.0)
                  & (orient[s] * (dx * vy[s] - dy * vx[s]) > 0.0)
                  & _front_face_ok(cy[cell], si[s], ly)
                  & _front_face_ok(cx[cell], sj[s], lx)
                  & (cell != flat[s]))
        lit[cell[inside]] = False
    return lit.reshape(ny, nx)


def shadow_volume(scene: Scene, combine: str = "mean", occluder_threshold: float = 0.0) -> ClassicResult:
    """Hard shadows of every light by exact 2D shadow volumes, semi-opaque cells as opaque.

    Parameters
    ----------
    scene : Scene
        A 2D scene; absorption ``(ny, nx, 3)``.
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
        ``visibility`` ``(n_lights, ny, nx)`` bool; ``method="shadow_volume"``,
        ``blackboard=None``, ``depth=None``; ``stats`` holds ``seconds`` and ``occluders``.

    Raises
    ------
    ValueError
        For a 3D scene, an unknown ``combine`` or a threshold outside ``[0, 1]``.
    """
    scene = check_scene(scene)
    combine = check_combine(combine)
    threshold = check_threshold(occluder_threshold)
    start = time.perf_counter()
    occ = occluder_mask(scene.absorption, threshold)
    visibility = np.stack([shadow_volume_visibility(occ, light.position) for light in scene.lights])
    stats = {"occluders": int(occ.sum())}
    result = make_result(scene, visibility, "shadow_volume", combine, stats)
    result.stats["seconds"] = time.perf_counter() - start
    return result
