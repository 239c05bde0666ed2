"""Light groups: lines, rings, disks, rectangles and spheres of point lights.

The paper builds soft shadows from many point lights: each light gives a hard shading and the
composition is their average (``combine="mean"``). These helpers place such sets of lights.
Every function returns a list of :class:`~warp_mas.scene.PointLight` that all share the
group's ``color``, ``intensity`` and ``falloff``; positions are in grid coordinates, array-axis
order (``(y, x)`` in 2D, ``(z, y, x)`` in 3D). Placement is deterministic (no random numbers).

The helpers do not check that the lights lie inside a grid; :class:`~warp_mas.scene.Scene`
does that.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .scene import PointLight

__all__ = ["line_lights", "circle_lights", "disk_lights", "rect_lights", "sphere_lights", "plane_basis"]

#: The golden angle, in radians, used by the Vogel spiral and the Fibonacci sphere.
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))

#: Unit normals for ``axis="z" | "y" | "x"`` in ``(z, y, x)`` order.
AXES = {"z": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "x": (0.0, 0.0, 1.0)}

#: Upper limit on the number of lights one group may hold (a guard against typos).
MAX_COUNT = 65536


def _point(value, name: str, ndim: int | None = None) -> np.ndarray:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a sequence of numbers, got {value!r}")
    if not all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in value):
        raise TypeError(f"{name} must be a sequence of numbers, got {value!r}")
    arr = np.asarray(value, dtype=np.float64)
    allowed = (ndim,) if ndim else (2, 3)
    if arr.shape not in [(n,) for n in allowed]:
        raise ValueError(f"{name} must have {ndim or '2 or 3'} components, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _count(value, name: str = "count") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if not (1 <= int(value) <= MAX_COUNT):
        raise ValueError(f"{name} must be in [1, {MAX_COUNT}], got {value!r}")
    return int(value)


def _length(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {value!r}")
    if not (math.isfinite(float(value)) and float(value) >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return float(value)


def _lights(points: np.ndarray, color, intensity, falloff) -> list[PointLight]:
    return [PointLight(position=tuple(float(v) for v in p), color=color, intensity=intensity, falloff=falloff)
            for p in points]


def plane_basis(normal) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal vectors ``(u, v)`` spanning the plane perpendicular to ``normal``.

    Deterministic: ``u`` is the coordinate axis least aligned with ``normal`` (first of z, y, x
    on ties) made perpendicular to it, and ``v = normal x u``. For ``normal = z`` this gives
    ``u = y``, ``v = x``.

    Parameters
    ----------
    normal : {"z", "y", "x"} or sequence of 3 float
        The plane normal in ``(z, y, x)`` order; need not be unit length.
    """
    if isinstance(normal, str):
        if normal not in AXES:
            raise ValueError(f"axis must be one of {tuple(AXES)} or a 3-vector, got {normal!r}")
        normal = AXES[normal]
    n = _point(normal, "normal", 3)
    length = float(np.linalg.norm(n))
    if length == 0.0:
        raise ValueError(f"normal must not be the zero vector, got {tuple(normal)!r}")
    n = n / length
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = helper - np.dot(helper, n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return u, v


def line_lights(start: Sequence[float], end: Sequence[float], count: int, color=(1.0, 1.0, 1.0),
                intensity: float = 1.0, falloff: str = "none") -> list[PointLight]:
    """``count`` lights evenly spaced from ``start`` to ``end``, both included.

    Parameters
    ----------
    start, end : sequence of float
        End points, ``(y, x)`` or ``(z, y, x)``.
    count : int
        Number of lights, ``>= 1``; one light sits at the midpoint.
    color, intensity, falloff
        Shared by every light (see :class:`~warp_mas.scene.PointLight`).

    Returns
    -------
    list of PointLight
    """
    a = _point(start, "start")
    b = _point(end, "end", a.size)
    count = _count(count)
    t = np.array([0.5]) if count == 1 else np.linspace(0.0, 1.0, count)
    return _lights(a + t[:, None] * (b - a), color, intensity, falloff)


def circle_lights(center: Sequence[float], radius: float, count: int, color=(1.0, 1.0, 1.0),
                  intensity: float = 1.0, falloff: str = "none", filled: bool = False,
                  phase_deg: float = 0.0) -> list[PointLight]:
    """2D lights on a ring (or filling a disk) around ``center``.

    Parameters
    ----------
    center : sequence of 2 float
        ``(y, x)``.
    radius : float
        Ring radius in cells, ``>= 0``.
    count : int
        Number of lights, ``>= 1``.
    filled : bool, optional
        False (default): on the ring, at angles ``phase + 360 * k / count`` degrees measured
        from the +x axis towards +y, i.e. ``(y, x) = center + radius * (sin t, cos t)``.
        True: filling the disk with a Vogel (golden-angle) spiral, ``r_k = radius *
        sqrt((k + 0.5) / count)``; a single light sits at the centre.
    phase_deg : float, optional
        Rotation of the whole pattern, in degrees.
    color, intensity, falloff
        Shared by every light.
    """
    c = _point(center, "center", 2)
    radius = _length(radius, "radius")
    count = _count(count)
    if isinstance(phase_deg, bool) or not isinstance(phase_deg, (int, float, np.integer, np.floating)):
        raise TypeError(f"phase_deg must be a number, got {phase_deg!r}")
    if not math.isfinite(float(phase_deg)):
        raise ValueError(f"phase_deg must be finite, got {phase_deg!r}")
    phase = math.radians(float(phase_deg))
    k = np.arange(count, dtype=np.float64)
    if filled:
        r = radius * np.sqrt((k + 0.5) / count) if count > 1 else np.zeros(1)
        t = phase + k * GOLDEN_ANGLE
    else:
        r = np.full(count, radius)
        t = phase + 2.0 * math.pi * k / count
    points = c + np.stack([r * np.sin(t), r * np.cos(t)], axis=1)
    return _lights(points, color, intensity, falloff)


def disk_lights(center: Sequence[float], radius: float, count: int, axis="z", color=(1.0, 1.0, 1.0),
                intensity: float = 1.0, falloff: str = "none") -> list[PointLight]:
    """3D lights filling a flat disk (an area light), placed on a Vogel spiral.

    Light ``k`` sits at radius ``radius * sqrt((k + 0.5) / count)`` and angle ``k`` times the
    golden angle in the disk's plane, which spreads any count evenly over the area; a single
    light sits at the centre.

    Parameters
    ----------
    center : sequence of 3 float
        ``(z, y, x)``.
    radius : float
        Disk radius in cells, ``>= 0``.
    count : int
        Number of lights, ``>= 1``.
    axis : {"z", "y", "x"} or sequence of 3 float, optional
        The disk's normal (default ``"z"``: a horizontal disk when +z is up). The in-plane
        axes come from :func:`plane_basis`.
    color, intensity, falloff
        Shared by every light.
    """
    c = _point(center, "center", 3)
    radius = _length(radius, "radius")
    count = _count(count)
    u, v = plane_basis(axis)
    k = np.arange(count, dtype=np.float64)
    r = radius * np.sqrt((k + 0.5) / count) if count > 1 else np.zeros(1)
    t = k * GOLDEN_ANGLE
    points = c + (r * np.cos(t))[:, None] * u + (r * np.sin(t))[:, None] * v
    return _lights(points, color, intensity, falloff)


def rect_lights(center: Sequence[float], u: Sequence[float], v: Sequence[float], counts=(4, 4),
                color=(1.0, 1.0, 1.0), intensity: float = 1.0, falloff: str = "none") -> list[PointLight]:
    """3D lights on a regular grid over the rectangle ``center + s * u + t * v``, ``s, t in [-1, 1]``.

    Parameters
    ----------
    center : sequence of 3 float
        ``(z, y, x)``.
    u, v : sequence of 3 float
        Half-edge vectors: the corners are ``center +- u +- v``.
    counts : (int, int), optional
        ``(nu, nv)`` lights along ``u`` and ``v``, spaced evenly with the edges included (as
        in :func:`line_lights`; a count of 1 sits on the centre line). ``nu * nv`` lights in
        all, ordered with ``v`` varying fastest.
    color, intensity, falloff
        Shared by every light.
    """
    c = _point(center, "center", 3)
    u = _point(u, "u", 3)
    v = _point(v, "v", 3)
    if isinstance(counts, (str, bytes)) or not hasattr(counts, "__len__") or len(counts) != 2:
        raise TypeError(f"counts must be a pair of ints (nu, nv), got {counts!r}")
    nu, nv = _count(counts[0], "counts[0]"), _count(counts[1], "counts[1]")
    if nu * nv > MAX_COUNT:
        raise ValueError(f"counts must give at most {MAX_COUNT} lights, got {counts!r}")
    s = np.zeros(1) if nu == 1 else np.linspace(-1.0, 1.0, nu)
    t = np.zeros(1) if nv == 1 else np.linspace(-1.0, 1.0, nv)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    points = c + ss.reshape(-1, 1) * u + tt.reshape(-1, 1) * v
    return _lights(points, color, intensity, falloff)


def sphere_lights(center: Sequence[float], radius: float, count: int, color=(1.0, 1.0, 1.0),
                  intensity: float = 1.0, falloff: str = "none") -> list[PointLight]:
    """Lights spread over a sphere's surface (3D, a Fibonacci lattice) or a ring (2D).

    Parameters
    ----------
    center : sequence of 2 or 3 float
        A 2D centre gives :func:`circle_lights` on the ring.
    radius : float
        ``>= 0``.
    count : int
        ``>= 1``; a single light sits at the centre.
    color, intensity, falloff
        Shared by every light.
    """
    c = _point(center, "center")
    if c.size == 2:
        return circle_lights(center, radius, count, color=color, intensity=intensity, falloff=falloff)
    radius = _length(radius, "radius")
    count = _count(count)
    if count == 1:
        return _lights(c[None, :], color, intensity, falloff)
    k = np.arange(count, dtype=np.float64)
    z = 1.0 - 2.0 * (k + 0.5) / count
    ring = np.sqrt(1.0 - z * z)
    t = k * GOLDEN_ANGLE
    points = c + radius * np.stack([z, ring * np.sin(t), ring * np.cos(t)], axis=1)
    return _lights(points, color, intensity, falloff)
