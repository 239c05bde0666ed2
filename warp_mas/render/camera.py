"""A pinhole camera for viewing 3D scenes, in grid coordinates.

Everything follows ``docs/conventions.md``: positions and directions are ``(z, y, x)`` in grid
coordinates (one cell is one unit of length, cell ``(k, i, j)`` covers
``[k, k+1) x [i, i+1) x [j, j+1)``), and the default ``up`` is ``+z`` = ``(1, 0, 0)``.

Image orientation: row 0 is the top of the image (the side ``up`` points to) and the image's
right-hand side is ``forward x up`` taken in the right-handed physical frame ``(x, y, z)``.
For example a camera looking along ``+y`` with ``up = +z`` sees ``+x`` on its right, and a
camera above the grid looking down ``-z`` with ``up = +y`` sees ``+x`` on its right as well,
like an image of a ``(ny, nx)`` slice flipped upside down. ``fov_deg`` is the vertical field
of view; the horizontal one follows from the aspect ratio ``w / h``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

#: Keys a scene file's ``[camera]`` table may hold.
CAMERA_KEYS = ("position", "look_at", "up", "fov_deg", "size")

#: Default framing: the camera looks at the grid centre from this elevation above the plane
#: normal to ``up`` and this azimuth (a 3/4 view from the low-y, low-x side), and stands far
#: enough that the grid's bounding sphere fits the narrower field of view with this margin.
DEFAULT_ELEVATION_DEG = 30.0
DEFAULT_AZIMUTH_DEG = 35.0
DEFAULT_FOV_DEG = 45.0  # as scenefile.CAMERA_DEFAULTS
DEFAULT_SIZE = (512, 512)
DEFAULT_UP = (1.0, 0.0, 0.0)
FRAMING_MARGIN = 1.05

#: ``|forward x up|`` below this counts as ``up`` parallel to the look direction.
_PARALLEL_EPS = 1.0e-6


def _vector3(value, name: str) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a sequence of 3 numbers (z, y, x), got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a sequence of 3 numbers (z, y, x), got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must have 3 components (z, y, x), got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


def _fov(value) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"Camera.fov_deg must be a number, got {value!r}")
    fov = float(value)
    if not (math.isfinite(fov) and 0.0 < fov < 180.0):
        raise ValueError(f"Camera.fov_deg must be in (0, 180) degrees, got {value!r}")
    return fov


def _size(value) -> tuple[int, int]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(f"Camera.size must be two ints (h, w), got {value!r}")
    if any(isinstance(v, bool) or not isinstance(v, Integral) for v in value):
        raise TypeError(f"Camera.size must be two ints (h, w), got {value!r}")
    if min(value) < 1:
        raise ValueError(f"Camera.size must be >= 1 pixel along each axis (h, w), got {tuple(value)!r}")
    return int(value[0]), int(value[1])


def _zyx_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for vectors stored ``(z, y, x)``, computed in the right-handed ``(x, y, z)`` frame."""
    return np.cross(a[::-1], b[::-1])[::-1]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera in grid coordinates ``(z, y, x)``.

    Parameters
    ----------
    position : sequence of 3 float
        Eye position ``(z, y, x)``; it may lie inside or outside the grid.
    look_at : sequence of 3 float
        A point the camera looks at; must differ from ``position``.
    up : sequence of 3 float, optional
        Approximate up direction of the image (need not be unit length or orthogonal to the
        look direction, but must not be parallel to it). Default ``+z`` = ``(1, 0, 0)``.
    fov_deg : float, optional
        Vertical field of view in degrees, in ``(0, 180)``.
    size : (int, int), optional
        Image size ``(h, w)`` in pixels, each ``>= 1``.

    Raises
    ------
    ValueError
        Naming the field and value: non-finite or wrong-length vectors, ``look_at == position``,
        ``up`` parallel to the look direction, ``fov_deg`` outside ``(0, 180)``, a size < 1.
    TypeError
        For values of the wrong type.
    """

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = DEFAULT_UP
    fov_deg: float = DEFAULT_FOV_DEG
    size: tuple[int, int] = DEFAULT_SIZE

    def __post_init__(self):
        position = _vector3(self.position, "Camera.position")
        look_at = _vector3(self.look_at, "Camera.look_at")
        up = _vector3(self.up, "Camera.up")
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "look_at", look_at)
        object.__setattr__(self, "up", up)

        object.__setattr__(self, "fov_deg", _fov(self.fov_deg))
        object.__setattr__(self, "size", _size(self.size))

        forward = np.subtract(look_at, position)
        norm = float(np.linalg.norm(forward))
        if not norm > 0.0:
            raise ValueError(f"Camera.look_at must differ from Camera.position (degenerate look direction), "
                             f"got position={position!r}, look_at={look_at!r}")
        up_norm = float(np.linalg.norm(up))
        if not up_norm > 0.0:
            raise ValueError(f"Camera.up must be a non-zero vector, got {up!r}")
        side = _zyx_cross(forward / norm, np.asarray(up) / up_norm)
        if float(np.linalg.norm(side)) < _PARALLEL_EPS:
            raise ValueError(f"Camera.up {up!r} is parallel to the look direction {tuple(forward / norm)!r} "
                             f"(from position {position!r} to look_at {look_at!r})")

    # -- derived quantities -------------------------------------------------------------------

    @property
    def height(self) -> int:
        return self.size[0]

    @property
    def width(self) -> int:
        return self.size[1]

    @property
    def aspect(self) -> float:
        """``w / h``."""
        return self.size[1] / self.size[0]

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit ``(forward, right, up)`` vectors, ``(z, y, x)`` float64, orthonormal.

        ``right = forward x up`` in the right-handed ``(x, y, z)`` frame; the returned ``up`` is
        the given one made orthogonal to ``forward``.
        """
        forward = np.subtract(self.look_at, self.position)
        forward = forward / np.linalg.norm(forward)
        right = _zyx_cross(forward, np.asarray(self.up, dtype=np.float64))
        right = right / np.linalg.norm(right)
        up = _zyx_cross(right, forward)
        return forward, right, up / np.linalg.norm(up)

    def ray_direction(self, row: float, col: float) -> np.ndarray:
        """Unit direction ``(z, y, x)`` through the image point ``(row, col)``, in pixels
        (pixel centres at ``+0.5``); the same formula the render kernel uses."""
        forward, right, up = self.basis()
        tan_half = math.tan(math.radians(self.fov_deg) * 0.5)
        h, w = self.size
        sx = (2.0 * col / w - 1.0) * tan_half * (w / h)
        sy = (1.0 - 2.0 * row / h) * tan_half
        d = forward + sx * right + sy * up
        return d / np.linalg.norm(d)

    def replace(self, **changes) -> "Camera":
        """A copy with some fields replaced (and validated again)."""
        fields = dict(position=self.position, look_at=self.look_at, up=self.up, fov_deg=self.fov_deg,
                      size=self.size)
        fields.update(changes)
        return Camera(**fields)

    # -- constructors -------------------------------------------------------------------------

    @classmethod
    def framing(cls, shape, *, fov_deg: float = DEFAULT_FOV_DEG, size=DEFAULT_SIZE, up=DEFAULT_UP,
                look_at=None) -> "Camera":
        """A 3/4 view from above that frames the whole grid ``shape = (nz, ny, nx)``.

        The camera looks at ``look_at`` (default the grid centre) from ``DEFAULT_ELEVATION_DEG``
        above the plane normal to ``up`` and ``DEFAULT_AZIMUTH_DEG`` around it (from the low-y,
        low-x side for the default ``up``), at the distance where the grid's bounding sphere
        (about the grid centre) fits the narrower of the vertical and horizontal fields of view
        with a 5% margin. That distance exceeds the sphere's radius, so the camera is outside
        the grid.
        """
        shape = tuple(int(n) for n in shape)
        if len(shape) != 3 or min(shape) < 1:
            raise ValueError(f"Camera.framing needs a 3D grid shape (nz, ny, nx), got {shape!r}")
        fov_deg, size = _fov(fov_deg), _size(size)
        up = _vector3(up, "Camera.up")
        up_v = np.asarray(up, dtype=np.float64)
        if not np.linalg.norm(up_v) > 0.0:
            raise ValueError(f"Camera.up must be a non-zero vector, got {up!r}")
        up_v = up_v / np.linalg.norm(up_v)
        centre = np.array(shape, dtype=np.float64) * 0.5
        target = centre if look_at is None else np.array(_vector3(look_at, "Camera.look_at"))
        radius = 0.5 * float(np.linalg.norm(shape)) + float(np.linalg.norm(target - centre))
        half = math.radians(fov_deg) * 0.5
        half_h = math.atan(math.tan(half) * size[1] / size[0])
        distance = FRAMING_MARGIN * radius / math.sin(min(half, half_h))

        # Two horizontal directions (perpendicular to up): "towards low y" and "towards low x"
        # for the default up = +z, Gram-Schmidt'ed for any other up.
        horizontal = []
        for ref in ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0)):
            v = np.asarray(ref)
            for b in [up_v] + horizontal:
                v = v - np.dot(v, b) * b
            if np.linalg.norm(v) > 1e-3:
                horizontal.append(v / np.linalg.norm(v))
            if len(horizontal) == 2:
                break
        el, az = math.radians(DEFAULT_ELEVATION_DEG), math.radians(DEFAULT_AZIMUTH_DEG)
        offset = (math.sin(el) * up_v
                  + math.cos(el) * (math.cos(az) * horizontal[0] + math.sin(az) * horizontal[1]))
        position = target + distance * offset
        return cls(position=tuple(position), look_at=tuple(target), up=up, fov_deg=fov_deg, size=size)

    @classmethod
    def from_scene(cls, scene) -> "Camera":
        """The camera of a 3D scene: its ``[camera]`` table, with what it leaves out filled in.

        ``scene.camera`` (a dict with keys among ``position``, ``look_at``, ``up``, ``fov_deg``,
        ``size = [h, w]``) or, when it is ``None`` or empty, ``Camera.framing(scene.shape)``.
        Missing keys default to ``up = +z``, ``fov_deg = 45``, ``size = [512, 512]``,
        ``look_at`` = the grid centre, and ``position`` = the default framing of the grid for the
        given ``look_at``, ``up``, ``fov_deg`` and ``size``.

        Raises
        ------
        ValueError
            For a 2D scene, an unknown key, or an invalid value (naming key and value).
        """
        shape = tuple(scene.shape)
        if len(shape) != 3:
            raise ValueError(f"a camera needs a 3D scene (nz, ny, nx), got grid shape {shape!r}")
        table = scene.camera or {}
        if not isinstance(table, dict):
            raise TypeError(f"scene.camera must be a dict (the [camera] table), got {type(table).__name__}")
        unknown = sorted(set(table) - set(CAMERA_KEYS))
        if unknown:
            raise ValueError(f"scene.camera has unknown key {unknown[0]!r} (value {table[unknown[0]]!r}); "
                             f"allowed keys are {CAMERA_KEYS}")
        up = table.get("up", DEFAULT_UP)
        fov_deg = table.get("fov_deg", DEFAULT_FOV_DEG)
        size = table.get("size", DEFAULT_SIZE)
        look_at = table.get("look_at")
        if "position" in table:
            if look_at is None:
                look_at = tuple(np.array(shape, dtype=np.float64) * 0.5)
            return cls(position=table["position"], look_at=look_at, up=up, fov_deg=fov_deg, size=size)
        return cls.framing(shape, fov_deg=fov_deg, size=size, up=up, look_at=look_at)
