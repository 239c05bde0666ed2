"""Step 1 of the paper, scene initialisation: the absorption grid (object agents) and the
point lights (light agents), validated once so that every later step can trust them.

Coordinates follow ``docs/conventions.md``: array-axis order, ``(y, x)`` in 2D and ``(z, y, x)`` in
3D; cell ``(i, j)`` covers ``[i, i+1) x [j, j+1)``; one cell is one unit of length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

#: Absorption of the two materials that always exist, per RGB channel and cell length.
EMPTY = (0.0, 0.0, 0.0)
OPAQUE = (1.0, 1.0, 1.0)

FALLOFFS = ("none", "inverse", "inverse_square")

#: The kernels index cells with 32-bit integers.
MAX_CELLS = 2**31 - 1


def _as_vector(value, length: int, field_name: str) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``length`` finite floats, or raise naming the field."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{field_name} must be a sequence of {length} numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{field_name} must be a sequence of {length} numbers, got {value!r}") from None
    if arr.shape != (length,):
        raise ValueError(f"{field_name} must have {length} components, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field_name} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class PointLight:
    """A light agent: a point that emits ``intensity * color`` in every direction.

    Parameters
    ----------
    position : sequence of float
        ``(y, x)`` in 2D or ``(z, y, x)`` in 3D, in grid coordinates (cell centres at ``+0.5``).
    color : sequence of 3 float, optional
        Linear RGB colour, each channel ``>= 0``.
    intensity : float, optional
        Scale of the emitted colour, ``>= 0``.
    falloff : {"none", "inverse", "inverse_square"}, optional
        Distance attenuation: none (the paper), ``1/r`` or ``1/r**2`` with ``r`` in cells,
        clamped below at half a cell so that the light's own cell stays finite.
    """

    position: tuple[float, ...]
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    falloff: str = "none"

    def __post_init__(self):
        pos = np.asarray(self.position, dtype=np.float64) if not isinstance(self.position, str) else None
        if pos is None or pos.ndim != 1 or pos.size not in (2, 3):
            raise ValueError(f"PointLight.position must have 2 (y, x) or 3 (z, y, x) components, got {self.position!r}")
        object.__setattr__(self, "position", _as_vector(self.position, pos.size, "PointLight.position"))
        color = _as_vector(self.color, 3, "PointLight.color")
        if min(color) < 0.0:
            raise ValueError(f"PointLight.color must be >= 0 in every channel, got {self.color!r}")
        object.__setattr__(self, "color", color)
        if isinstance(self.intensity, (bool, str)) or not isinstance(self.intensity, (int, float, np.floating, np.integer)):
            raise TypeError(f"PointLight.intensity must be a number, got {self.intensity!r}")
        intensity = float(self.intensity)
        if not math.isfinite(intensity) or intensity < 0.0:
            raise ValueError(f"PointLight.intensity must be finite and >= 0, got {self.intensity!r}")
        object.__setattr__(self, "intensity", intensity)
        with np.errstate(over="ignore"):
            as_float32 = np.float32(intensity), np.asarray(color, np.float32)
            radiance = as_float32[0] * as_float32[1]
        if not (np.isfinite(as_float32[0]) and np.all(np.isfinite(as_float32[1])) and np.all(np.isfinite(radiance))):
            raise ValueError(f"PointLight intensity * color must be finite in float32 (the kernels' precision, "
                             f"at most {float(np.finfo(np.float32).max):.4g}), got intensity={self.intensity!r}, "
                             f"color={self.color!r}")
        if self.falloff not in FALLOFFS:
            raise ValueError(f"PointLight.falloff must be one of {FALLOFFS}, got {self.falloff!r}")

    @property
    def ndim(self) -> int:
        return len(self.position)


@dataclass
class Scene:
    """A grid of object agents and the light agents that illuminate it.

    Parameters
    ----------
    absorption : array_like, shape ``(ny, nx, 3)`` or ``(nz, ny, nx, 3)``
        Fraction of each RGB channel absorbed over one cell length, in ``[0, 1]``:
        0 is empty, 1 is opaque, anything between is semi-opaque.
    lights : sequence of PointLight
        At least one light, each strictly inside the grid.
    voxel_size : float, optional
        World size of one cell, used only when exporting.
    origin : sequence of float, optional
        World position of the grid's corner ``(0, 0[, 0])``, used only when exporting.
    name : str, optional
        A label carried into file metadata.
    objects : list, optional
        The object descriptions the grid was built from (kept by scene files so that
        objects can be moved later); empty for a scene built from an array.
    render : dict, optional
        Default propagation settings from a scene file's ``[render]`` table
        (``method``, ``combine``, ``samples``); arguments of ``propagate`` override them.
    animation : list, optional
        Keyframes from a scene file's ``[[animation]]`` tables.
    camera : dict, optional
        The ``[camera]`` table of a 3D scene file, for ``render_view``.
    albedo : array_like, shape ``absorption.shape``, optional, keyword-only
        Diffuse reflectance (RGB, in ``[0, 1]``) of the opaque cells' surfaces, used by
        ``propagate(..., bounces=N)``; None (default) reflects nothing. Values at cells that
        are not opaque are ignored.
    """

    absorption: np.ndarray
    lights: Sequence[PointLight]
    voxel_size: float = 1.0
    origin: tuple[float, ...] | None = None
    name: str = "scene"
    objects: list = field(default_factory=list)
    render: dict = field(default_factory=dict)
    animation: list = field(default_factory=list)
    camera: dict | None = None
    albedo: np.ndarray | None = field(default=None, kw_only=True)

    def __post_init__(self):
        self.absorption = validate_absorption(self.absorption)
        if self.albedo is not None:
            self.albedo = validate_albedo(self.albedo, self.absorption.shape)
        self.lights = validate_lights(self.lights, self.absorption.shape[:-1])
        if isinstance(self.voxel_size, bool) or not isinstance(self.voxel_size, (int, float, np.floating, np.integer)):
            raise TypeError(f"Scene.voxel_size must be a number, got {self.voxel_size!r}")
        if not (math.isfinite(self.voxel_size) and self.voxel_size > 0):
            raise ValueError(f"Scene.voxel_size must be finite and > 0, got {self.voxel_size!r}")
        self.voxel_size = float(self.voxel_size)
        if self.origin is None:
            self.origin = (0.0,) * self.ndim
        self.origin = _as_vector(self.origin, self.ndim, "Scene.origin")

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape without the RGB axis: ``(ny, nx)`` or ``(nz, ny, nx)``."""
        return tuple(self.absorption.shape[:-1])

    @property
    def ndim(self) -> int:
        return self.absorption.ndim - 1

    @property
    def light_positions(self) -> np.ndarray:
        return np.array([light.position for light in self.lights], dtype=np.float32)

    @property
    def light_colors(self) -> np.ndarray:
        return np.array([light.color for light in self.lights], dtype=np.float32)

    @property
    def light_intensities(self) -> np.ndarray:
        return np.array([light.intensity for light in self.lights], dtype=np.float32)

    def __repr__(self) -> str:
        from .describe import nbytes_text, plural, range_text, shape_text

        extra = "".join([f", {plural(len(self.objects), 'object')}" if self.objects else "",
                         f", {len(self.animation)} keyframe table(s)" if self.animation else "",
                         ", camera" if self.camera else "",
                         f", voxel_size={self.voxel_size:g}" if self.voxel_size != 1.0 else ""])
        return (f"Scene({self.name!r}, {shape_text(self.shape)} grid, {plural(len(self.lights), 'light')}, "
                f"absorption {range_text(self.absorption)}{extra}, {nbytes_text(self.absorption.nbytes)})")

    def replace(self, **changes) -> "Scene":
        """Return a copy of the scene with some fields replaced (and validated again)."""
        fields = dict(absorption=self.absorption, lights=list(self.lights), voxel_size=self.voxel_size,
                      origin=self.origin, name=self.name, objects=list(self.objects),
                      render=dict(self.render), animation=list(self.animation), camera=self.camera,
                      albedo=self.albedo)
        fields.update(changes)
        return Scene(**fields)


#: Host bytes per absorption value while validating: the float32 copy and a boolean temporary.
_VALIDATE_BYTES = 4 + 1


def _check_shape_before_copy(absorption) -> None:
    """Shape and memory checks of an array-like that already has a shape (a NumPy array, a
    broadcast view), before it is copied: a huge view must not be materialised first."""
    shape = getattr(absorption, "shape", None)
    if not isinstance(shape, tuple) or not all(isinstance(n, (int, np.integer)) for n in shape):
        return
    if len(shape) not in (3, 4) or shape[-1] != 3:
        raise ValueError(f"absorption must have shape (ny, nx, 3) or (nz, ny, nx, 3), got {shape}")
    cells = math.prod(int(n) for n in shape[:-1])
    if cells > MAX_CELLS:
        raise ValueError(f"absorption has {cells} cells, more than the {MAX_CELLS} that 32-bit cell "
                         f"indices address, got shape {shape}")
    from .memory import require

    require(cells * 3 * _VALIDATE_BYTES, f"Scene.absorption of shape {shape} (copied as float32)",
            "use a smaller grid", host=True)


def validate_absorption(absorption) -> np.ndarray:
    """Check an absorption grid and return it as a C-contiguous float32 array (a copy)."""
    if hasattr(absorption, "numpy") and not isinstance(absorption, np.ndarray):
        absorption = absorption.numpy()  # a Warp array
    _check_shape_before_copy(absorption)
    try:
        grid = np.array(absorption, dtype=np.float32, order="C", copy=True)
    except (TypeError, ValueError):
        raise TypeError(f"absorption must be an array of numbers, got {type(absorption).__name__}") from None
    if grid.ndim not in (3, 4) or grid.shape[-1] != 3:
        raise ValueError(f"absorption must have shape (ny, nx, 3) or (nz, ny, nx, 3), got {grid.shape}")
    if min(grid.shape[:-1]) < 1:
        raise ValueError(f"absorption must have at least one cell along each axis, got {grid.shape}")
    if grid.size // 3 > MAX_CELLS:
        raise ValueError(f"absorption has {grid.size // 3} cells, more than the {MAX_CELLS} that 32-bit cell "
                         f"indices address, got shape {grid.shape}")
    if not np.all(np.isfinite(grid)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(grid))[0])
        raise ValueError(f"absorption must be finite, got {grid[bad]} at index {bad}")
    if grid.size and (grid.min() < 0.0 or grid.max() > 1.0):
        outside = (grid < 0.0) | (grid > 1.0)
        bad = tuple(int(i) for i in np.argwhere(outside)[0])
        raise ValueError(f"absorption must be in [0, 1], got {grid[bad]} at index {bad}")
    return grid


def validate_albedo(albedo, shape: tuple[int, ...]) -> np.ndarray:
    """Check an albedo grid (the absorption grid's ``shape``, RGB in [0, 1]) and return it as a
    C-contiguous float32 copy."""
    if hasattr(albedo, "numpy") and not isinstance(albedo, np.ndarray):
        albedo = albedo.numpy()
    try:
        grid = np.array(albedo, dtype=np.float32, order="C", copy=True)
    except (TypeError, ValueError):
        raise TypeError(f"albedo must be an array of numbers, got {type(albedo).__name__}") from None
    if grid.shape != tuple(shape):
        raise ValueError(f"albedo must have the absorption grid's shape {tuple(shape)}, got {grid.shape}")
    if not np.all(np.isfinite(grid)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(grid))[0])
        raise ValueError(f"albedo must be finite, got {grid[bad]} at index {bad}")
    if grid.size and (grid.min() < 0.0 or grid.max() > 1.0):
        bad = tuple(int(i) for i in np.argwhere((grid < 0.0) | (grid > 1.0))[0])
        raise ValueError(f"albedo must be in [0, 1], got {grid[bad]} at index {bad}")
    return grid


def validate_lights(lights, shape: tuple[int, ...]) -> list[PointLight]:
    """Check that there is at least one light and that each lies inside the grid."""
    if isinstance(lights, PointLight):
        lights = [lights]
    if lights is None or isinstance(lights, (str, bytes)) or not hasattr(lights, "__iter__"):
        raise TypeError(f"lights must be a PointLight or a sequence of PointLight, got {lights!r}")
    lights = list(lights)
    if not lights:
        raise ValueError("lights must hold at least one PointLight, got []")
    for k, light in enumerate(lights):
        if not isinstance(light, PointLight):
            raise TypeError(f"lights[{k}] must be a PointLight, got {type(light).__name__}")
        if light.ndim != len(shape):
            raise ValueError(f"lights[{k}].position {light.position} has {light.ndim} components, "
                             f"but the grid is {len(shape)}D with shape {shape}")
        for axis, (p, n) in enumerate(zip(light.position, shape)):
            if not (0.0 <= p < n):
                raise ValueError(f"lights[{k}].position {light.position} is outside the grid of shape "
                                 f"{shape} (axis {axis}: {p} not in [0, {n}))")
    return lights
