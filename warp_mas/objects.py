"""Object shapes rasterised into an absorption grid (the paper's object agents, drawn in cells).

Every shape is a small frozen dataclass in grid coordinates, array-axis order (``(y, x)`` in
2D, ``(z, y, x)`` in 3D, see ``docs/conventions.md``), with an RGB ``material`` absorption in
``[0, 1]``. A cell belongs to a shape when its **centre** ``(i + 0.5, j + 0.5[, k + 0.5])``
lies inside the shape. Shapes that reach outside the grid are clipped silently, so a moved
object may leave the grid partly or wholly.

2D shapes: :class:`Box`, :class:`Disk`, :class:`Polygon`, :class:`MaskObject`.
3D shapes: :class:`Box`, :class:`Sphere`, :class:`Cylinder`, :class:`VoxelObject`.

Every shape offers

- ``ndim`` -- 2 or 3;
- ``bounds()`` -- float lower and upper corners of an axis-aligned box holding the shape;
- ``translated(offset)`` -- a moved copy;
- ``mask(shape)`` -- the boolean cells the shape paints in a grid of that shape;
- ``rasterize_into(grid)`` -- paints the material into an ``(..., 3)`` float array in place.

:func:`rasterize` paints a list of shapes over a background; later shapes overwrite earlier
ones cell by cell.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from .scene import EMPTY, OPAQUE

__all__ = [
    "Box",
    "Disk",
    "Polygon",
    "MaskObject",
    "Sphere",
    "Cylinder",
    "VoxelObject",
    "rasterize",
    "load_mask",
    "as_material",
    "SHAPES_2D",
    "SHAPES_3D",
]

#: Pillow-readable image suffixes accepted for 2D masks.
IMAGE_SUFFIXES = (".png", ".bmp", ".gif", ".tif", ".tiff", ".jpg", ".jpeg")

#: Largest magnitude of a coordinate, radius or offset, in cells. Grids hold at most 2**31
#: cells, so nothing beyond this can touch one, and squares of such values stay far from
#: float64 overflow (1e300 would overflow to inf and NaN in the geometry).
MAX_COORDINATE = 1e12

#: Largest mask image or voxel array read from a file (cells), checked from the file's header
#: before its data is decoded: the largest grid a scene file may ask for (512**3).
MAX_MASK_CELLS = 2 ** 27


# --------------------------------------------------------------------------- validation


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _vector(value, length: int | None, name: str) -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats (``length`` of them when given)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{name} must be a sequence of numbers, got {value!r}")
    if not all(_is_number(v) for v in value):
        raise TypeError(f"{name} must be a sequence of numbers, got {value!r}")
    if length is not None and len(value) != length:
        raise ValueError(f"{name} must have {length} components, got {value!r}")
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if any(abs(v) > MAX_COORDINATE for v in out):
        raise ValueError(f"{name} must be within +-{MAX_COORDINATE:g} (grid coordinates, in cells), got {value!r}")
    return out


def _position(value, name: str, ndim: int | None = None) -> tuple[float, ...]:
    """A 2 or 3 component point (exactly ``ndim`` when given)."""
    out = _vector(value, None, name)
    allowed = (ndim,) if ndim is not None else (2, 3)
    if len(out) not in allowed:
        want = f"{ndim}" if ndim is not None else "2 (y, x) or 3 (z, y, x)"
        raise ValueError(f"{name} must have {want} components, got {value!r}")
    return out


def _radius(value, name: str) -> float:
    if not _is_number(value):
        raise TypeError(f"{name} must be a number, got {value!r}")
    r = float(value)
    if not (math.isfinite(r) and r > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    if r > MAX_COORDINATE:
        raise ValueError(f"{name} must be <= {MAX_COORDINATE:g} (cells), got {value!r}")
    return r


def as_material(value, name: str = "material") -> tuple[float, float, float]:
    """Check an RGB absorption and return it as a tuple of three floats in ``[0, 1]``.

    Parameters
    ----------
    value : sequence of 3 float
        Fraction of red, green and blue absorbed over one cell length.
    name : str, optional
        Field name used in error messages.

    Returns
    -------
    tuple of 3 float

    Raises
    ------
    TypeError
        If ``value`` is not a sequence of numbers.
    ValueError
        If it has the wrong length or a component outside ``[0, 1]``.
    """
    rgb = _vector(value, 3, name)
    if min(rgb) < 0.0 or max(rgb) > 1.0:
        raise ValueError(f"{name} must be in [0, 1] in every channel, got {value!r}")
    return rgb  # type: ignore[return-value]


def _check_grid(grid, ndim: int) -> np.ndarray:
    if not isinstance(grid, np.ndarray):
        raise TypeError(f"grid must be a numpy array, got {type(grid).__name__}")
    if grid.ndim != ndim + 1 or grid.shape[-1] != 3:
        raise ValueError(f"a {ndim}D object needs a grid of shape {'(ny, nx, 3)' if ndim == 2 else '(nz, ny, nx, 3)'}, "
                         f"got {grid.shape}")
    return grid


def _check_shape(shape, ndim: int | None = None) -> tuple[int, ...]:
    if isinstance(shape, (str, bytes)) or not hasattr(shape, "__len__"):
        raise TypeError(f"shape must be a sequence of ints, got {shape!r}")
    if not all(isinstance(n, (int, np.integer)) and not isinstance(n, (bool, np.bool_)) for n in shape):
        raise TypeError(f"shape must be a sequence of ints, got {shape!r}")
    shape = tuple(int(n) for n in shape)
    if len(shape) not in ((ndim,) if ndim else (2, 3)):
        raise ValueError(f"shape must have {ndim or '2 or 3'} components, got {shape!r}")
    if min(shape) < 1:
        raise ValueError(f"shape must be positive along every axis, got {shape!r}")
    return shape


# --------------------------------------------------------------------------- geometry helpers


def _window(lower, upper, shape) -> tuple[slice, ...] | None:
    """Index window of the cells whose centres may lie in ``[lower, upper]``, clipped to the grid."""
    window = []
    for lo, hi, n in zip(lower, upper, shape):
        if not (lo <= hi):  # NaN bounds, or an empty box
            return None
        lo, hi = min(max(float(lo), -1.0), n + 1.0), min(max(float(hi), -1.0), n + 1.0)  # inf-safe
        start = max(0, math.ceil(lo - 0.5))
        stop = min(n, math.floor(hi - 0.5) + 1)
        if stop <= start:
            return None
        window.append(slice(int(start), int(stop)))
    return tuple(window)


def _centres(window: tuple[slice, ...]) -> list[np.ndarray]:
    """Broadcastable cell-centre coordinates (float64) of a window, one array per axis."""
    axes = [np.arange(s.start, s.stop, dtype=np.float64) + 0.5 for s in window]
    return list(np.ix_(*axes))


class _Shape:
    """Methods shared by every shape; subclasses provide ``ndim``, ``bounds`` and ``_covers``."""

    material: tuple[float, float, float]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _covers(self, centres: list[np.ndarray]) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _footprint(self, shape: tuple[int, ...]):
        """``(window, values)``: the window of cells touched and, over it, a boolean mask
        (or a float density for voxel data), or ``None`` when nothing lies inside the grid."""
        lower, upper = self.bounds()
        window = _window(lower, upper, shape)
        if window is None:
            return None
        covered = np.broadcast_to(self._covers(_centres(window)), tuple(s.stop - s.start for s in window))
        return window, covered

    def mask(self, shape: Sequence[int]) -> np.ndarray:
        """Boolean array of ``shape``: the cells this object paints (clipped to the grid)."""
        shape = _check_shape(shape, self.ndim)
        out = np.zeros(shape, dtype=bool)
        footprint = self._footprint(shape)
        if footprint is not None:
            window, values = footprint
            out[window] = values > 0 if values.dtype != bool else values
        return out

    def rasterize_into(self, grid: np.ndarray) -> np.ndarray:
        """Paint this object's material into ``grid`` (shape ``(..., 3)``) in place.

        Cells whose centres lie inside the object are overwritten; the others are left alone.

        Parameters
        ----------
        grid : np.ndarray, shape ``(ny, nx, 3)`` or ``(nz, ny, nx, 3)``
            Absorption grid matching the object's dimension.

        Returns
        -------
        np.ndarray
            ``grid`` itself.
        """
        grid = _check_grid(grid, self.ndim)
        footprint = self._footprint(grid.shape[:-1])
        if footprint is None:
            return grid
        window, values = footprint
        region = grid[window]
        material = np.asarray(self.material, dtype=grid.dtype)
        if values.dtype == bool:
            region[values] = material
        else:
            inside = values > 0
            region[inside] = values[inside][:, None].astype(grid.dtype) * material
        return grid

    def translated(self, offset: Sequence[float]):
        """Return a copy moved by ``offset`` (grid coordinates, array-axis order)."""
        offset = np.asarray(_vector(offset, self.ndim, "offset"))
        return self._moved(offset)

    def _moved(self, offset: np.ndarray):  # pragma: no cover - abstract
        raise NotImplementedError


def _shift(point, offset) -> tuple[float, ...]:
    return tuple(float(p + o) for p, o in zip(point, offset))


# --------------------------------------------------------------------------- analytic shapes


@dataclass(frozen=True)
class Box(_Shape):
    """Axis-aligned box ``min <= centre < max`` (2D or 3D).

    Parameters
    ----------
    min, max : sequence of float
        Lower and upper corners, ``(y, x)`` or ``(z, y, x)``; ``max > min`` on every axis.
        With integer corners the box holds ``prod(max - min)`` cells.
    material : sequence of 3 float, optional
        RGB absorption per cell length (default opaque).
    """

    min: tuple[float, ...]
    max: tuple[float, ...]
    material: tuple[float, float, float] = OPAQUE

    def __post_init__(self):
        lo = _position(self.min, "Box.min")
        hi = _position(self.max, "Box.max", len(lo))
        if any(h <= l for l, h in zip(lo, hi)):
            raise ValueError(f"Box.max must be > Box.min on every axis, got min={self.min!r}, max={self.max!r}")
        object.__setattr__(self, "min", lo)
        object.__setattr__(self, "max", hi)
        object.__setattr__(self, "material", as_material(self.material, "Box.material"))

    @property
    def ndim(self) -> int:
        return len(self.min)

    def bounds(self):
        return np.array(self.min), np.array(self.max)

    def _covers(self, centres):
        inside = np.ones((1,) * self.ndim, dtype=bool)
        for c, lo, hi in zip(centres, self.min, self.max):
            inside = inside & (c >= lo) & (c < hi)
        return inside

    def _moved(self, offset):
        return replace(self, min=_shift(self.min, offset), max=_shift(self.max, offset))


class _Ball(_Shape):
    """Cells whose centres lie within ``radius`` of ``center``: a disk in 2D, a sphere in 3D."""

    def __post_init__(self):
        name = type(self).__name__
        object.__setattr__(self, "center", _position(self.center, f"{name}.center", self.ndim))
        object.__setattr__(self, "radius", _radius(self.radius, f"{name}.radius"))
        object.__setattr__(self, "material", as_material(self.material, f"{name}.material"))

    def bounds(self):
        c = np.array(self.center)
        return c - self.radius, c + self.radius

    def _covers(self, centres):
        d2 = sum((c - p) ** 2 for c, p in zip(centres, self.center))
        return d2 <= self.radius ** 2

    def _moved(self, offset):
        return replace(self, center=_shift(self.center, offset))


@dataclass(frozen=True)
class Disk(_Ball):
    """2D disk: cells whose centres lie within ``radius`` of ``center`` (``(y, x)``)."""

    center: tuple[float, float]
    radius: float
    material: tuple[float, float, float] = OPAQUE

    ndim = 2


@dataclass(frozen=True)
class Sphere(_Ball):
    """3D ball: cells whose centres lie within ``radius`` of ``center`` (``(z, y, x)``)."""

    center: tuple[float, float, float]
    radius: float
    material: tuple[float, float, float] = OPAQUE

    ndim = 3


@dataclass(frozen=True)
class Cylinder(_Shape):
    """3D capped cylinder from ``start`` to ``end`` (any direction) with ``radius``.

    A cell is inside when its centre projects onto the axis segment (caps included) and lies
    within ``radius`` of the axis.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    radius: float
    material: tuple[float, float, float] = OPAQUE

    def __post_init__(self):
        start = _position(self.start, "Cylinder.start", 3)
        end = _position(self.end, "Cylinder.end", 3)
        if start == end:
            raise ValueError(f"Cylinder.end must differ from Cylinder.start, got start=end={self.start!r}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)
        object.__setattr__(self, "radius", _radius(self.radius, "Cylinder.radius"))
        object.__setattr__(self, "material", as_material(self.material, "Cylinder.material"))

    ndim = 3

    def bounds(self):
        a, b = np.array(self.start), np.array(self.end)
        d = b - a
        # Exact box of a capped cylinder: each cap disk extends r * sqrt(1 - (d_k / |d|)^2) along axis k.
        extent = self.radius * np.sqrt(np.clip(1.0 - d ** 2 / np.dot(d, d), 0.0, 1.0))
        return np.minimum(a, b) - extent, np.maximum(a, b) + extent

    def _covers(self, centres):
        d = np.array(self.end) - np.array(self.start)
        length = float(np.sqrt(np.dot(d, d)))
        axis = d / length
        rel = [c - s for c, s in zip(centres, self.start)]
        along = sum(r * u for r, u in zip(rel, axis))                 # distance along the axis
        dist2 = sum((r - along * u) ** 2 for r, u in zip(rel, axis))  # squared distance to the axis,
        # from the perpendicular part itself (|p|^2 - along^2 cancels badly far from the start)
        return (along >= 0.0) & (along <= length) & (dist2 <= self.radius ** 2)

    def _moved(self, offset):
        return replace(self, start=_shift(self.start, offset), end=_shift(self.end, offset))


@dataclass(frozen=True)
class Polygon(_Shape):
    """2D polygon, filled with the even-odd rule (self-intersections make holes).

    Parameters
    ----------
    points : sequence of (y, x)
        At least three vertices, in order; the last connects back to the first.
    material : sequence of 3 float, optional
    """

    points: tuple[tuple[float, float], ...]
    material: tuple[float, float, float] = OPAQUE

    def __post_init__(self):
        if isinstance(self.points, (str, bytes)) or not hasattr(self.points, "__len__"):
            raise TypeError(f"Polygon.points must be a sequence of (y, x) points, got {self.points!r}")
        points = tuple(_position(p, f"Polygon.points[{k}]", 2) for k, p in enumerate(self.points))
        if len(points) < 3:
            raise ValueError(f"Polygon.points must hold at least 3 points, got {self.points!r}")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "material", as_material(self.material, "Polygon.material"))

    ndim = 2

    def bounds(self):
        p = np.array(self.points)
        return p.min(axis=0), p.max(axis=0)

    def _covers(self, centres):
        py, px = centres  # (h, 1), (1, w)
        inside = np.zeros((py.shape[0], px.shape[1]), dtype=bool)
        pts = self.points
        for (y0, x0), (y1, x1) in zip(pts, pts[1:] + pts[:1]):
            if y0 == y1:
                continue  # a horizontal edge never crosses a horizontal ray
            straddles = (y0 > py) != (y1 > py)                  # (h, 1)
            x_cross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)    # (h, 1)
            inside ^= straddles & (px < x_cross)
        return inside

    def _moved(self, offset):
        return replace(self, points=tuple(_shift(p, offset) for p in self.points))


# --------------------------------------------------------------------------- array data


def _too_many_cells(path: Path, what: str, shape) -> ValueError:
    cells = math.prod(int(n) for n in shape)
    return ValueError(f"mask file {str(path)!r} holds {what} of shape {tuple(int(n) for n in shape)} "
                      f"({cells} cells), more than the limit of {MAX_MASK_CELLS} cells")


def _npy_problem(path: Path) -> str | None:
    """What is wrong with a ``.npy`` file whose header names more data than the file holds."""
    try:
        with open(path, "rb") as handle:
            version = np.lib.format.read_magic(handle)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read(handle)
            start = handle.tell()
        need = math.prod(shape) * dtype.itemsize
        have = path.stat().st_size - start
    except Exception:  # noqa: BLE001 - only a better message is at stake; np.load's stands otherwise
        return None
    if need > have:
        return (f"its header claims an array of shape {tuple(shape)} and dtype {dtype} ({need} bytes), "
                f"but the file holds {have} bytes of data (truncated or damaged)")
    return None


def _read_npy(path: Path) -> np.ndarray:
    """A ``.npy`` array, its header checked (size, and the file holding that much) before the data
    is read; pickled object arrays are refused."""
    try:
        mapped = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - numpy's header parser raises ValueError, SyntaxError,
        # tokenize.TokenError, TypeError, ... on damaged headers: all mean the file cannot be read
        raise ValueError(f"cannot read mask file {str(path)!r}: {_npy_problem(path) or exc}") from None
    if not isinstance(mapped, np.ndarray):  # pragma: no cover - np.load of a .npy gives an array
        raise ValueError(f"cannot read mask file {str(path)!r}: not a single array")
    if mapped.size > MAX_MASK_CELLS:
        raise _too_many_cells(path, "an array", mapped.shape)
    try:
        return np.array(mapped)
    except (OSError, ValueError) as exc:  # pragma: no cover - a file that shrank while read
        raise ValueError(f"cannot read mask file {str(path)!r}: {exc}") from None


#: Pillow modes of one channel deeper than 8 bits, and the value that is white in each.
_DEEP_MODES = {"I;16": 65535.0, "I;16L": 65535.0, "I;16B": 65535.0, "I;16N": 65535.0, "I": 65535.0, "F": 1.0}


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Luminance in ``[0, 1]`` at the image's own depth (8 or 16 bits) and alpha (or None).

    The size in the header is checked before any pixel is decoded (a small file may claim a
    huge image); whatever Pillow raises on a damaged file becomes a ValueError naming it."""
    import struct
    import warnings

    from PIL import Image

    size = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as image:
                width, height = image.size
                if width * height > MAX_MASK_CELLS:
                    size = (height, width)
                else:
                    image.load()
                    if image.mode in _DEEP_MODES:
                        white = _DEEP_MODES[image.mode]
                        luminance = np.clip(np.asarray(image, dtype=np.float32) / np.float32(white), 0.0, 1.0)
                    else:
                        luminance = np.asarray(image.convert("L"), dtype=np.float32) / 255.0
                    has_alpha = "A" in image.getbands() or "transparency" in image.info
                    alpha = (np.asarray(image.convert("RGBA"), dtype=np.float32)[..., 3] / 255.0
                             if has_alpha else None)
    except (OSError, ValueError, SyntaxError, EOFError, IndexError, TypeError, KeyError, ZeroDivisionError,
            struct.error, Image.DecompressionBombError) as exc:  # Pillow on damaged or hostile files
        raise ValueError(f"cannot read mask image {str(path)!r}: {exc}") from None
    if size is not None:
        raise _too_many_cells(path, "an image", size)
    return luminance, alpha


def load_mask(path, ndim: int = 2, threshold: float = 0.5, invert: bool = False) -> np.ndarray:
    """Read a mask or density array from an image (2D) or a ``.npy`` file (2D or 3D).

    Parameters
    ----------
    path : str or os.PathLike
        An image Pillow reads (``.png``, ``.bmp``, ``.gif``, ``.tif``, ``.jpg``; 2D only) or a
        ``.npy`` file.
    ndim : {2, 3}, optional
        Dimension the array must have.
    threshold : float, optional
        Images only: a pixel is **inside** when its luminance (0 black .. 1 white) is
        ``< threshold``, i.e. dark pixels draw the object on a light background. Pixels whose
        alpha is below one half are always outside. 16-bit greyscale images are read at their
        own depth (65535 is white).
    invert : bool, optional
        Swap inside and outside (images and boolean ``.npy`` masks), so that bright pixels
        draw the object.

    Returns
    -------
    np.ndarray
        ``bool`` for images, boolean and integer arrays (non-zero is inside); ``float32`` in
        ``[0, 1]`` for floating-point arrays (a density that scales the material per cell).
        Row 0 of an image is ``y = 0``.

    Raises
    ------
    ValueError
        Missing or unreadable file, wrong dimension, density outside ``[0, 1]``, or more than
        :data:`MAX_MASK_CELLS` cells (found from the file's header, before its data is read).
    """
    path = Path(os.fspath(path))
    if ndim not in (2, 3):
        raise ValueError(f"ndim must be 2 or 3, got {ndim!r}")
    if not _is_number(threshold) or not (0.0 <= float(threshold) <= 1.0):
        raise ValueError(f"threshold must be a number in [0, 1], got {threshold!r}")
    try:
        exists = path.is_file()
    except OSError as exc:  # a name longer than the file system allows, and the like
        raise ValueError(f"cannot open mask file {str(path)[:200]!r}: {exc.strerror or exc}") from None
    if not exists:
        raise ValueError(f"mask file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        data = _read_npy(path)
        if data.ndim != ndim:
            raise ValueError(f"mask file {str(path)!r} holds a {data.ndim}D array of shape {data.shape}, "
                             f"expected {ndim}D")
        if data.dtype == bool or np.issubdtype(data.dtype, np.integer):
            mask = data != 0
            return ~mask if invert else mask
        if np.issubdtype(data.dtype, np.floating):
            if invert:
                raise ValueError(f"invert applies to boolean masks, but {str(path)!r} holds float densities")
            if not np.all(np.isfinite(data)) or data.min(initial=0.0) < 0.0 or data.max(initial=0.0) > 1.0:
                raise ValueError(f"mask file {str(path)!r} holds densities outside [0, 1] "
                                 f"(min {np.nanmin(data)}, max {np.nanmax(data)})")
            return data.astype(np.float32)
        raise ValueError(f"mask file {str(path)!r} has dtype {data.dtype}, expected bool, integer or float")
    if suffix in IMAGE_SUFFIXES:
        if ndim != 2:
            raise ValueError(f"images give 2D masks; use a .npy file for 3D voxels, got {str(path)!r}")
        luminance, alpha = _read_image(path)
        mask = luminance < float(threshold)
        if invert:
            mask = ~mask
        if alpha is not None:
            mask &= alpha >= 0.5
        return mask
    raise ValueError(f"mask file {str(path)!r} must be a .npy file or an image ({', '.join(IMAGE_SUFFIXES)})")


class _ArrayShape(_Shape):
    """A boolean mask or float density array placed with its cell 0 at ``origin``."""

    data: np.ndarray
    origin: tuple[float, ...]
    _ndim: int = 2

    def _setup(self, label: str):
        data = self.data
        if isinstance(data, (str, bytes, os.PathLike)):
            raise TypeError(f"{label}.data must be an array; use {label}.from_file for files, got {data!r}")
        data = np.asarray(data)
        if data.ndim != self._ndim:
            raise ValueError(f"{label}.data must be {self._ndim}D, got shape {data.shape}")
        if data.dtype == bool or np.issubdtype(data.dtype, np.integer):
            data = data != 0
        elif np.issubdtype(data.dtype, np.floating):
            if not np.all(np.isfinite(data)) or data.min(initial=0.0) < 0.0 or data.max(initial=0.0) > 1.0:
                raise ValueError(f"{label}.data densities must be finite and in [0, 1]")
            data = data.astype(np.float32)
        else:
            raise TypeError(f"{label}.data must be bool, integer or float, got dtype {data.dtype}")
        data = np.array(data, copy=True)
        data.setflags(write=False)
        object.__setattr__(self, "data", data)
        origin = (0,) * self._ndim if self.origin is None else self.origin
        object.__setattr__(self, "origin", _position(origin, f"{label}.origin", self._ndim))
        object.__setattr__(self, "material", as_material(self.material, f"{label}.material"))

    @property
    def ndim(self) -> int:
        return self._ndim

    @property
    def is_density(self) -> bool:
        """True when ``data`` is a float density rather than a boolean mask."""
        return self.data.dtype != bool

    def _start(self) -> np.ndarray:
        # data cell a covers [origin + a, origin + a + 1); grid cell i is inside when its centre
        # i + 0.5 lies there, i.e. i = a + ceil(origin - 0.5) (= a + origin for integer origins).
        return np.ceil(np.array(self.origin) - 0.5).astype(np.int64)

    def bounds(self):
        lo = np.array(self.origin)
        return lo, lo + np.array(self.data.shape, dtype=np.float64)

    def _footprint(self, shape):
        start = self._start()
        window, source = [], []
        for s, m, n in zip(start, self.data.shape, shape):
            lo, hi = max(0, int(s)), min(int(n), int(s) + int(m))
            if hi <= lo:
                return None
            window.append(slice(lo, hi))
            source.append(slice(lo - int(s), hi - int(s)))
        return tuple(window), self.data[tuple(source)]

    def _moved(self, offset):
        return replace(self, origin=_shift(self.origin, offset))


@dataclass(frozen=True, eq=False)
class MaskObject(_ArrayShape):
    """2D object from a boolean mask (or float density) whose cell ``(0, 0)`` sits at ``origin``.

    Parameters
    ----------
    data : array_like, 2D
        Boolean (or integer, non-zero inside) mask: inside cells get ``material``. A float array
        in ``[0, 1]`` is a density: cells with density ``d > 0`` get ``d * material``.
        Cells outside the mask (False or 0) leave the grid unchanged.
    origin : sequence of 2 float, optional
        Grid cell of ``data[0, 0]`` (default ``(0, 0)``); integers in scene files.
    material : sequence of 3 float, optional
    source : str, optional
        File the mask was read from, for reference only.

    See Also
    --------
    MaskObject.from_file : read ``data`` from a PNG image or a ``.npy`` file.
    """

    data: np.ndarray
    origin: tuple[float, float] | None = None
    material: tuple[float, float, float] = OPAQUE
    source: str | None = field(default=None, compare=False)

    _ndim = 2

    def __post_init__(self):
        self._setup("MaskObject")

    @classmethod
    def from_file(cls, path, origin=None, material=OPAQUE, threshold: float = 0.5, invert: bool = False):
        """Read the mask with :func:`load_mask` (dark image pixels inside, see there)."""
        data = load_mask(path, ndim=cls._ndim, threshold=threshold, invert=invert)
        return cls(data=data, origin=origin, material=material, source=os.fspath(path))


@dataclass(frozen=True, eq=False)
class VoxelObject(_ArrayShape):
    """3D object from voxel data whose cell ``(0, 0, 0)`` sits at ``origin``.

    Parameters
    ----------
    data : array_like, 3D
        Boolean mask (inside cells get ``material``) or float density in ``[0, 1]`` (cells
        with ``d > 0`` get ``d * material``); zero cells leave the grid unchanged.
    origin : sequence of 3 float, optional
        Grid cell of ``data[0, 0, 0]`` (default ``(0, 0, 0)``).
    material : sequence of 3 float, optional
    source : str, optional
        File the data was read from, for reference only.
    """

    data: np.ndarray
    origin: tuple[float, float, float] | None = None
    material: tuple[float, float, float] = OPAQUE
    source: str | None = field(default=None, compare=False)

    _ndim = 3

    def __post_init__(self):
        self._setup("VoxelObject")

    @classmethod
    def from_file(cls, path, origin=None, material=OPAQUE, invert: bool = False):
        """Read the voxels from a ``.npy`` file with :func:`load_mask`."""
        data = load_mask(path, ndim=cls._ndim, invert=invert)
        return cls(data=data, origin=origin, material=material, source=os.fspath(path))


#: Shape classes by dimension.
SHAPES_2D = (Box, Disk, Polygon, MaskObject)
SHAPES_3D = (Box, Sphere, Cylinder, VoxelObject)


# --------------------------------------------------------------------------- the whole grid


def rasterize(objects: Sequence[_Shape], shape: Sequence[int], background=EMPTY) -> np.ndarray:
    """Paint objects, in order, over a uniform background.

    Parameters
    ----------
    objects : sequence of shapes
        All of the grid's dimension; later objects overwrite earlier ones cell by cell.
    shape : sequence of int
        ``(ny, nx)`` or ``(nz, ny, nx)``.
    background : sequence of 3 float, optional
        RGB absorption of the cells no object covers (default empty).

    Returns
    -------
    np.ndarray
        float32 array of shape ``shape + (3,)``.
    """
    shape = _check_shape(shape)
    background = as_material(background, "background")
    objects = list(objects)
    for k, obj in enumerate(objects):
        if not isinstance(obj, _Shape):
            raise TypeError(f"objects[{k}] must be a shape (Box, Disk, ...), got {type(obj).__name__}")
        if obj.ndim != len(shape):
            raise ValueError(f"objects[{k}] is a {obj.ndim}D {type(obj).__name__}, but the grid is "
                             f"{len(shape)}D with shape {shape}")
    grid = np.empty(shape + (3,), dtype=np.float32)
    grid[...] = np.asarray(background, dtype=np.float32)
    for obj in objects:
        obj.rasterize_into(grid)
    return grid
