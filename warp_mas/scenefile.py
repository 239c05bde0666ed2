"""TOML scene files -> :class:`~warp_mas.scene.Scene`.

The format is documented in ``docs/scene-files.md``. In short: ``[grid]`` (shape, voxel size,
origin, background material), ``[materials]`` (name -> RGB absorption per cell length),
``[[objects]]`` (shapes painted in order, later ones on top), ``[[lights]]`` (point lights and
light groups), ``[render]`` (method, combine, samples, frames), ``[[animation]]`` (keyframed
object offsets) and ``[camera]`` (3D only).

Everything is validated before any grid is allocated. Every problem raises
:class:`SceneFileError` (a ``ValueError``; :class:`SceneFileTypeError` is also a ``TypeError``
and :class:`SceneFileNotFoundError` also a ``FileNotFoundError``) whose message names the file,
the key as a dotted path and the offending value::

    scenes/room.toml: objects[2].radius = -3: must be > 0
"""

from __future__ import annotations

import difflib
import math
import os
from pathlib import Path
from typing import Any, Mapping

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

import numpy as np

from . import lights as light_groups
from .objects import (MAX_COORDINATE, Box, Cylinder, Disk, MaskObject, Polygon, Sphere, VoxelObject,
                      load_mask, rasterize)
from .scene import EMPTY, FALLOFFS, OPAQUE, PointLight, Scene

__all__ = ["load_scene", "parse_scene", "loads_scene", "SceneFileError", "SceneFileTypeError",
           "SceneFileNotFoundError", "BUILTIN_MATERIALS", "RENDER_DEFAULTS", "CAMERA_DEFAULTS"]

#: Materials every scene has; they cannot be redefined.
BUILTIN_MATERIALS = {"empty": EMPTY, "opaque": OPAQUE}

#: ``[render]`` keys and their defaults (``frames`` defaults to the last keyframe + 1, or 1).
RENDER_DEFAULTS = {"method": "bresenham", "combine": "mean", "samples": 1}
METHODS = ("bresenham", "exact")
COMBINES = ("mean", "sum")

#: ``[camera]`` defaults (``look_at`` defaults to the grid centre).
CAMERA_DEFAULTS = {"up": (1.0, 0.0, 0.0), "fov_deg": 45.0, "size": (512, 512)}

#: Largest grid a scene file may ask for (512**3 cells).
MAX_CELLS = 2 ** 27
MAX_SAMPLES = 4096
MAX_FRAMES = 100_000
MAX_IMAGE_SIDE = 16384
#: Host bytes per cell while a scene file loads: the rasterised float32 RGB grid, and the
#: Scene's validated copy with its temporaries (``warp_mas.scene``).
BYTES_PER_LOADED_CELL = 3 * 4 + 3 * 5

#: Most point lights a scene file may hold, all [[lights]] tables and groups together.
MAX_LIGHTS = light_groups.MAX_COUNT

TOP_KEYS = ("name", "grid", "materials", "objects", "lights", "render", "animation", "camera")
GRID_KEYS = ("shape", "voxel_size", "origin", "background")
RENDER_KEYS = ("method", "combine", "samples", "frames", "bounces")
#: Keys of a material given as a table, ``name = { absorption = ..., albedo = [r, g, b] }``.
MATERIAL_TABLE_KEYS = ("absorption", "albedo")
#: Largest ``[render] bounces`` (as ``warp_mas.interreflection.MAX_BOUNCES``).
MAX_BOUNCES = 64
CAMERA_KEYS = ("position", "look_at", "up", "fov_deg", "size")

#: Per shape: (required keys, optional keys), besides ``shape`` and ``material``.
OBJECT_KEYS = {
    "box": (("min", "max"), ()),
    "disk": (("center", "radius"), ()),
    "polygon": (("points",), ()),
    "mask": (("path",), ("origin", "threshold", "invert")),
    "sphere": (("center", "radius"), ()),
    "cylinder": (("start", "end", "radius"), ()),
    "voxels": (("path",), ("origin", "invert")),
}
SHAPES_BY_NDIM = {2: ("box", "disk", "polygon", "mask"), 3: ("box", "sphere", "cylinder", "voxels")}

#: Per light kind: (required keys, optional keys), besides ``kind``, ``color``, ``intensity``, ``falloff``.
LIGHT_KEYS = {
    "point": (("position",), ()),
    "line": (("start", "end", "count"), ()),
    "circle": (("center", "radius", "count"), ("filled", "phase_deg")),
    "disk": (("center", "radius", "count"), ("axis", "normal")),
    "rect": (("center", "u", "v", "counts"), ()),
    "sphere": (("center", "radius", "count"), ()),
}
LIGHTS_BY_NDIM = {2: ("point", "line", "circle"), 3: ("point", "line", "disk", "rect", "sphere")}
LIGHT_COMMON = ("kind", "color", "intensity", "falloff")


# --------------------------------------------------------------------------- errors


class SceneFileError(ValueError):
    """An invalid scene file. ``source``, ``key`` and ``value`` say where and what."""

    def __init__(self, message: str, source: str | None = None, key: str | None = None, value: Any = None):
        super().__init__(message)
        self.source, self.key, self.value = source, key, value


class SceneFileTypeError(SceneFileError, TypeError):
    """A scene file value of the wrong type (also a ``TypeError``)."""


class SceneFileNotFoundError(SceneFileError, FileNotFoundError):
    """A scene file, or a file it names, that does not exist (also a ``FileNotFoundError``)."""


def _fmt(value) -> str:
    try:
        text = repr(value)
    except RecursionError:
        return "<a value nested too deeply to show>"
    return text if len(text) <= 160 else text[:150] + " ...]"


def _num(value) -> str:
    """A bound for a message: ``0`` rather than ``0.0``."""
    return str(int(value)) if float(value).is_integer() else str(value)


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Reader:
    """Validation helpers that know the file name and build messages with dotted keys."""

    def __init__(self, source: str, base_dir: Path | None):
        self.source = source
        self.base_dir = base_dir

    # -- raising
    def fail(self, key: str, value, problem: str, exc=SceneFileError):
        raise exc(f"{self.source}: {key} = {_fmt(value)}: {problem}", self.source, key, value)

    def type_fail(self, key: str, value, problem: str):
        self.fail(key, value, problem, SceneFileTypeError)

    def missing(self, key: str, problem: str = "missing required key"):
        raise SceneFileError(f"{self.source}: {key}: {problem}", self.source, key, None)

    # -- structure
    def table(self, value, key: str, what: str = "a table") -> dict:
        if not isinstance(value, dict):
            self.type_fail(key, value, f"must be {what}")
        return value

    def array_of_tables(self, value, key: str) -> list:
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            self.type_fail(key, value, f"must be an array of tables ([[{key}]])")
        return value

    def keys(self, table: Mapping, prefix: str, allowed, required=(), context: str = ""):
        for name in table:
            if name not in allowed:
                hint = difflib.get_close_matches(name, list(allowed), n=1)
                suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
                self.fail(_join(prefix, name), table[name],
                          f"unknown key{context} (allowed: {', '.join(sorted(allowed))}){suggestion}")
        for name in required:
            if name not in table:
                self.missing(_join(prefix, name), f"missing required key{context}")

    # -- scalars
    def number(self, value, key: str, minimum=None, maximum=None, open_min=False, open_max=False) -> float:
        if not _is_number(value):
            self.type_fail(key, value, "must be a number")
        if not math.isfinite(value):
            self.fail(key, value, "must be finite")
        if minimum is not None and (value <= minimum if open_min else value < minimum):
            self.fail(key, value, f"must be {'>' if open_min else '>='} {_num(minimum)}")
        if maximum is not None and (value >= maximum if open_max else value > maximum):
            self.fail(key, value, f"must be {'<' if open_max else '<='} {_num(maximum)}")
        return float(value)

    def integer(self, value, key: str, minimum=None, maximum=None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.type_fail(key, value, "must be an integer")
        if minimum is not None and value < minimum:
            self.fail(key, value, f"must be >= {minimum}")
        if maximum is not None and value > maximum:
            self.fail(key, value, f"must be <= {maximum}")
        return int(value)

    def boolean(self, value, key: str) -> bool:
        if not isinstance(value, bool):
            self.type_fail(key, value, "must be true or false")
        return value

    def string(self, value, key: str) -> str:
        if not isinstance(value, str):
            self.type_fail(key, value, "must be a string")
        return value

    def choice(self, value, key: str, choices, context: str = "") -> str:
        self.string(value, key)
        if value not in choices:
            hint = difflib.get_close_matches(value, list(choices), n=1)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            self.fail(key, value, f"must be one of {', '.join(repr(c) for c in choices)}{context}{suggestion}")
        return value

    # -- vectors
    def vector(self, value, key: str, length: int, what: str = "numbers", minimum=None) -> tuple[float, ...]:
        if not isinstance(value, list) or not all(_is_number(v) for v in value):
            self.type_fail(key, value, f"must be a list of {length} {what}")
        if len(value) != length:
            self.fail(key, value, f"must have {length} components, got {len(value)}")
        if not all(math.isfinite(v) for v in value):
            self.fail(key, value, "must be finite")
        if minimum is not None and min(value) < minimum:
            self.fail(key, value, f"every component must be >= {minimum}")
        return tuple(float(v) for v in value)

    def coords(self, value, key: str, length: int, what: str = "numbers") -> tuple[float, ...]:
        """A point, offset or direction in grid coordinates: finite and within +-MAX_COORDINATE."""
        out = self.vector(value, key, length, what)
        if max(abs(v) for v in out) > MAX_COORDINATE:
            self.fail(key, value, f"every component must be within +-{MAX_COORDINATE:g} (grid coordinates, in cells)")
        return out

    def length(self, value, key: str) -> float:
        """A radius: a finite number in (0, MAX_COORDINATE]."""
        return self.number(value, key, minimum=0.0, open_min=True, maximum=MAX_COORDINATE)

    def int_vector(self, value, key: str, length: int, minimum=None, maximum=None) -> tuple[int, ...]:
        if (not isinstance(value, list)
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
            self.type_fail(key, value, f"must be a list of {length} integers")
        if len(value) != length:
            self.fail(key, value, f"must have {length} components, got {len(value)}")
        if minimum is not None and min(value) < minimum:
            self.fail(key, value, f"every component must be >= {minimum}")
        if maximum is not None and max(value) > maximum:
            self.fail(key, value, f"every component must be <= {maximum}")
        return tuple(int(v) for v in value)

    def rgb(self, value, key: str) -> tuple[float, float, float]:
        rgb = self.vector(value, key, 3, "numbers (r, g, b)")
        if min(rgb) < 0.0 or max(rgb) > 1.0:
            self.fail(key, value, "absorption must be in [0, 1] in every channel")
        return rgb  # type: ignore[return-value]

    def albedo(self, value, key: str) -> tuple[float, float, float]:
        rgb = self.vector(value, key, 3, "numbers (r, g, b)")
        if min(rgb) < 0.0 or max(rgb) > 1.0:
            self.fail(key, value, "albedo must be in [0, 1] in every channel")
        return rgb  # type: ignore[return-value]

    def material(self, value, key: str, materials: Mapping[str, tuple]) -> tuple[float, float, float]:
        if isinstance(value, str):
            if value not in materials:
                hint = difflib.get_close_matches(value, list(materials), n=1)
                suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
                self.fail(key, value, f"unknown material (known: {', '.join(sorted(materials))}){suggestion}")
            return materials[value]
        if isinstance(value, list):
            return self.rgb(value, key)
        self.type_fail(key, value, "must be a material name or an inline [r, g, b] absorption")

    def file(self, value, key: str) -> Path:
        self.string(value, key)
        path = Path(value)
        if not path.is_absolute():
            path = (self.base_dir or Path.cwd()) / path
        try:
            found = path.is_file()
        except OSError as exc:  # e.g. a name longer than the file system allows
            self.fail(key, value, f"cannot look up the file: {exc.strerror or exc}")
        if not found:
            self.fail(key, value, f"file not found (looked for {str(path)!r})", SceneFileNotFoundError)
        return path


# --------------------------------------------------------------------------- sections


def _parse_grid(r: _Reader, data: Mapping):
    if "grid" not in data:
        r.missing("grid", "missing required table [grid]")
    grid = r.table(data["grid"], "grid")
    r.keys(grid, "grid", GRID_KEYS, required=("shape",))
    shape = grid["shape"]
    if not isinstance(shape, list) or not all(isinstance(n, int) and not isinstance(n, bool) for n in shape):
        r.type_fail("grid.shape", shape, "must be a list of integers [ny, nx] or [nz, ny, nx]")
    if len(shape) not in (2, 3):
        r.fail("grid.shape", shape, "must have 2 ([ny, nx]) or 3 ([nz, ny, nx]) components")
    if min(shape) < 1:
        r.fail("grid.shape", shape, "every component must be >= 1")
    if math.prod(shape) > MAX_CELLS:
        r.fail("grid.shape", shape, f"has {math.prod(shape)} cells, more than the limit of {MAX_CELLS}")
    from .memory import InsufficientMemoryError, require

    try:  # the rasterised grid (float32 RGB) and the Scene's validated copy of it
        require(math.prod(shape) * BYTES_PER_LOADED_CELL, "the grid", "use a smaller grid.shape", host=True)
    except InsufficientMemoryError as exc:
        r.fail("grid.shape", shape, str(exc))
    shape = tuple(shape)
    voxel_size = r.number(grid.get("voxel_size", 1.0), "grid.voxel_size", minimum=0.0, open_min=True)
    origin = r.vector(grid["origin"], "grid.origin", len(shape)) if "origin" in grid else (0.0,) * len(shape)
    return shape, voxel_size, origin


def _parse_materials(r: _Reader, data: Mapping) -> tuple[dict, dict]:
    """``(absorption, albedo)``: two dicts from material name to RGB (albedo 0 unless a
    material table gives one)."""
    materials = dict(BUILTIN_MATERIALS)
    albedos = {name: (0.0, 0.0, 0.0) for name in BUILTIN_MATERIALS}
    table = r.table(data.get("materials", {}), "materials")
    for name, value in table.items():
        key = f"materials.{name}"
        if name in BUILTIN_MATERIALS:
            r.fail(key, value, f"{name!r} is a built-in material ({list(BUILTIN_MATERIALS[name])}) and cannot be redefined")
        if isinstance(value, dict):
            r.keys(value, key, MATERIAL_TABLE_KEYS, required=("absorption",))
            absorption = value["absorption"]
            if isinstance(absorption, str):
                if absorption not in BUILTIN_MATERIALS:
                    r.fail(f"{key}.absorption", absorption, f"must be [r, g, b] or a built-in material "
                                                            f"({', '.join(BUILTIN_MATERIALS)})")
                materials[name] = BUILTIN_MATERIALS[absorption]
            else:
                materials[name] = r.rgb(absorption, f"{key}.absorption")
            albedos[name] = r.albedo(value["albedo"], f"{key}.albedo") if "albedo" in value else (0.0, 0.0, 0.0)
        else:
            materials[name] = r.rgb(value, key)
            albedos[name] = (0.0, 0.0, 0.0)
    return materials, albedos


def _object_albedo(r: _Reader, obj: Mapping, key: str, albedos: Mapping) -> tuple[float, float, float]:
    """An object's own ``albedo``, else its named material's, else 0 (an inline absorption)."""
    if "albedo" in obj:
        return r.albedo(obj["albedo"], f"{key}.albedo")
    material = obj.get("material", "opaque")
    return albedos[material] if isinstance(material, str) else (0.0, 0.0, 0.0)


def rasterize_albedo(objects, albedos, shape, background=(0.0, 0.0, 0.0)) -> np.ndarray | None:
    """Paint each object's albedo over the background's, in order, on the cells it covers
    (None when every albedo is 0)."""
    if not any(albedos) and not any(background):
        return None
    grid = np.empty(tuple(shape) + (3,), np.float32)
    grid[...] = background
    for obj, albedo in zip(objects, albedos):
        grid[obj.mask(shape)] = albedo
    return grid


def _parse_object(r: _Reader, obj: Mapping, key: str, ndim: int, materials: Mapping):
    if "shape" not in obj:
        r.missing(f"{key}.shape", "missing required key (one of: " + ", ".join(SHAPES_BY_NDIM[ndim]) + ")")
    kind = r.choice(obj["shape"], f"{key}.shape", tuple(OBJECT_KEYS))
    if kind not in SHAPES_BY_NDIM[ndim]:
        r.fail(f"{key}.shape", kind, f"is not a {ndim}D shape (the grid is {ndim}D; {ndim}D shapes: "
                                     f"{', '.join(SHAPES_BY_NDIM[ndim])})")
    required, optional = OBJECT_KEYS[kind]
    r.keys(obj, key, ("shape", "material", "albedo") + required + optional, required, context=f" for shape {kind!r}")
    material = r.material(obj.get("material", "opaque"), f"{key}.material", materials)
    k = lambda name: f"{key}.{name}"  # noqa: E731

    if kind == "box":
        lo = r.coords(obj["min"], k("min"), ndim)
        hi = r.coords(obj["max"], k("max"), ndim)
        if any(h <= l for l, h in zip(lo, hi)):
            r.fail(k("max"), obj["max"], f"must be > min = {obj['min']!r} on every axis")
        return Box(min=lo, max=hi, material=material)
    if kind in ("disk", "sphere"):
        center = r.coords(obj["center"], k("center"), ndim)
        radius = r.length(obj["radius"], k("radius"))
        cls = Disk if kind == "disk" else Sphere
        return cls(center=center, radius=radius, material=material)
    if kind == "polygon":
        points = obj["points"]
        if not isinstance(points, list):
            r.type_fail(k("points"), points, "must be a list of [y, x] points")
        if len(points) < 3:
            r.fail(k("points"), points, "must hold at least 3 points")
        pts = tuple(r.coords(p, f"{k('points')}[{i}]", 2, "numbers [y, x]") for i, p in enumerate(points))
        return Polygon(points=pts, material=material)
    if kind == "cylinder":
        start = r.coords(obj["start"], k("start"), 3)
        end = r.coords(obj["end"], k("end"), 3)
        if start == end:
            r.fail(k("end"), obj["end"], "must differ from start (a cylinder needs an axis)")
        radius = r.length(obj["radius"], k("radius"))
        return Cylinder(start=start, end=end, radius=radius, material=material)
    # mask / voxels
    path = r.file(obj["path"], k("path"))
    origin = r.int_vector(obj["origin"], k("origin"), ndim) if "origin" in obj else (0,) * ndim
    invert = r.boolean(obj["invert"], k("invert")) if "invert" in obj else False
    if kind == "voxels" and path.suffix.lower() != ".npy":
        r.fail(k("path"), obj["path"], "voxel data must be a .npy file")
    threshold = r.number(obj["threshold"], k("threshold"), 0.0, 1.0) if "threshold" in obj else 0.5
    try:
        data = load_mask(path, ndim=ndim, threshold=threshold, invert=invert)
    except ValueError as exc:
        r.fail(k("path"), obj["path"], str(exc))
    cls = MaskObject if kind == "mask" else VoxelObject
    return cls(data=data, origin=origin, material=material, source=str(path))


def _parse_objects(r: _Reader, data: Mapping, ndim: int, materials: Mapping, albedos: Mapping) -> tuple[list, list]:
    """The objects, and the albedo of each."""
    entries = r.array_of_tables(data.get("objects", []), "objects")
    objects = [_parse_object(r, obj, f"objects[{i}]", ndim, materials) for i, obj in enumerate(entries)]
    return objects, [_object_albedo(r, obj, f"objects[{i}]", albedos) for i, obj in enumerate(entries)]


def _inside(point, shape) -> bool:
    return all(0.0 <= p < n for p, n in zip(point, shape))


def _parse_light(r: _Reader, light: Mapping, key: str, shape: tuple[int, ...], before: int = 0) -> list[PointLight]:
    """The point lights of one [[lights]] table; ``before`` lights came from the tables above it."""
    ndim = len(shape)
    kind = r.choice(light.get("kind", "point"), f"{key}.kind", tuple(LIGHT_KEYS))
    if kind not in LIGHTS_BY_NDIM[ndim]:
        r.fail(f"{key}.kind", kind, f"is not available in {ndim}D (the grid is {ndim}D; {ndim}D kinds: "
                                    f"{', '.join(LIGHTS_BY_NDIM[ndim])})")
    required, optional = LIGHT_KEYS[kind]
    r.keys(light, key, LIGHT_COMMON + required + optional, required, context=f" for light kind {kind!r}")
    k = lambda name: f"{key}.{name}"  # noqa: E731
    common = dict(
        color=r.vector(light.get("color", [1.0, 1.0, 1.0]), k("color"), 3, "numbers (r, g, b)", minimum=0.0),
        intensity=r.number(light.get("intensity", 1.0), k("intensity"), minimum=0.0),
        falloff=r.choice(light.get("falloff", "none"), k("falloff"), FALLOFFS),
    )

    def within_total(name: str, n: int) -> int:
        if before + n > MAX_LIGHTS:
            r.fail(k(name), light[name], f"brings the scene to {before + n} lights, more than the limit of "
                                         f"{MAX_LIGHTS} in all [[lights]] tables together")
        return n

    count = lambda: within_total("count", r.integer(light["count"], k("count"), 1, light_groups.MAX_COUNT))  # noqa: E731,E501
    radius = lambda: r.length(light["radius"], k("radius"))  # noqa: E731

    def centre():
        c = r.coords(light["center"], k("center"), ndim)
        if not _inside(c, shape):
            r.fail(k("center"), light["center"], f"is outside the grid of shape {list(shape)}")
        return c

    if kind == "point":
        within_total("position", 1)
        position = r.vector(light["position"], k("position"), ndim)
        if not _inside(position, shape):
            r.fail(k("position"), light["position"],
                   f"is outside the grid of shape {list(shape)} (need 0 <= p < n on every axis)")
        return [PointLight(position=position, **common)]

    if kind == "line":
        start = r.coords(light["start"], k("start"), ndim)
        end = r.coords(light["end"], k("end"), ndim)
        group = light_groups.line_lights(start, end, count(), **common)
        blame = lambda p: "start" if np.linalg.norm(np.subtract(p, start)) <= np.linalg.norm(np.subtract(p, end)) else "end"  # noqa: E731,E501
    elif kind == "circle":
        c = centre()
        filled = r.boolean(light["filled"], k("filled")) if "filled" in light else False
        phase = r.number(light["phase_deg"], k("phase_deg")) if "phase_deg" in light else 0.0
        group = light_groups.circle_lights(c, radius(), count(), filled=filled, phase_deg=phase, **common)
        blame = lambda p: "radius"  # noqa: E731
    elif kind == "disk":
        c = centre()
        if "axis" in light and "normal" in light:
            r.fail(k("normal"), light["normal"], "give either axis or normal, not both")
        axis_key = "normal" if "normal" in light else "axis"
        axis = light.get(axis_key, "z")
        if isinstance(axis, str):
            r.choice(axis, k(axis_key), tuple(light_groups.AXES), context=" or a 3-vector")
        else:
            axis = r.coords(axis, k(axis_key), 3)
            if not any(axis):
                r.fail(k(axis_key), light[axis_key], "must not be the zero vector")
        group = light_groups.disk_lights(c, radius(), count(), axis=axis, **common)
        blame = lambda p: "radius"  # noqa: E731
    elif kind == "rect":
        c = centre()
        u = r.coords(light["u"], k("u"), 3)
        v = r.coords(light["v"], k("v"), 3)
        if not any(u):
            r.fail(k("u"), light["u"], "must not be the zero vector")
        if not any(v):
            r.fail(k("v"), light["v"], "must not be the zero vector")
        if np.linalg.norm(np.cross(u, v)) <= 1e-9 * np.linalg.norm(u) * np.linalg.norm(v):
            r.fail(k("v"), light["v"], f"must not be parallel to u = {light['u']!r}")
        counts = r.int_vector(light["counts"], k("counts"), 2, minimum=1, maximum=light_groups.MAX_COUNT)
        if counts[0] * counts[1] > light_groups.MAX_COUNT:
            r.fail(k("counts"), light["counts"], f"gives more than {light_groups.MAX_COUNT} lights")
        within_total("counts", counts[0] * counts[1])
        group = light_groups.rect_lights(c, u, v, counts, **common)

        def blame(p):
            # p = c + s u + t v; blame u when c + s u is already outside the grid, else v.
            d = np.subtract(p, c)
            s = np.dot(d, u) / np.dot(u, u) if np.dot(u, u) else 0.0
            return "u" if not _inside(np.add(c, np.multiply(s, u)), shape) else "v"
    else:  # sphere
        c = centre()
        group = light_groups.sphere_lights(c, radius(), count(), **common)
        blame = lambda p: "radius"  # noqa: E731

    for index, pl in enumerate(group):
        if not _inside(pl.position, shape):
            name = blame(pl.position)
            r.fail(k(name), light[name], f"light {index} of this {kind} group, at "
                                         f"{[round(p, 4) for p in pl.position]}, is outside the grid of shape "
                                         f"{list(shape)} (need 0 <= p < n on every axis)")
    return group


def _parse_lights(r: _Reader, data: Mapping, shape: tuple[int, ...]) -> list[PointLight]:
    if "lights" not in data:
        r.missing("lights", "missing: a scene needs at least one [[lights]] table")
    entries = r.array_of_tables(data["lights"], "lights")
    if not entries:
        r.fail("lights", entries, "a scene needs at least one [[lights]] table")
    out: list[PointLight] = []
    for i, light in enumerate(entries):
        out.extend(_parse_light(r, light, f"lights[{i}]", shape, len(out)))
    return out


def _parse_animation(r: _Reader, data: Mapping, n_objects: int, ndim: int) -> list[dict]:
    entries = r.array_of_tables(data.get("animation", []), "animation")
    tracks, animated = [], {}
    for i, entry in enumerate(entries):
        key = f"animation[{i}]"
        r.keys(entry, key, ("object", "keyframes"), ("object", "keyframes"))
        obj = r.integer(entry["object"], f"{key}.object", minimum=0)
        if obj >= n_objects:
            r.fail(f"{key}.object", obj, f"no such object: the scene has {n_objects} (indices 0..{n_objects - 1})"
                   if n_objects else "the scene has no [[objects]] to animate")
        if obj in animated:
            r.fail(f"{key}.object", obj, f"object {obj} is already animated by animation[{animated[obj]}]")
        animated[obj] = i
        frames = entry["keyframes"]
        if not isinstance(frames, list) or not all(isinstance(f, dict) for f in frames):
            r.type_fail(f"{key}.keyframes", frames, "must be an array of tables {frame = int, offset = [...]}")
        if not frames:
            r.fail(f"{key}.keyframes", frames, "must hold at least one keyframe")
        keyframes, seen = [], {}
        for j, frame in enumerate(frames):
            fkey = f"{key}.keyframes[{j}]"
            r.keys(frame, fkey, ("frame", "offset"), ("frame", "offset"))
            number = r.integer(frame["frame"], f"{fkey}.frame", minimum=0, maximum=MAX_FRAMES - 1)
            if number in seen:
                r.fail(f"{fkey}.frame", number, f"frame {number} already has a keyframe ({key}.keyframes[{seen[number]}])")
            seen[number] = j
            keyframes.append({"frame": number, "offset": r.coords(frame["offset"], f"{fkey}.offset", ndim),
                              "_key": f"{fkey}.frame"})
        keyframes.sort(key=lambda kf: kf["frame"])
        tracks.append({"object": obj, "keyframes": keyframes})
    return tracks


def _parse_render(r: _Reader, data: Mapping, tracks: list[dict]) -> dict:
    table = r.table(data.get("render", {}), "render")
    r.keys(table, "render", RENDER_KEYS)
    render = dict(RENDER_DEFAULTS)
    if "method" in table:
        render["method"] = r.choice(table["method"], "render.method", METHODS)
    if "combine" in table:
        render["combine"] = r.choice(table["combine"], "render.combine", COMBINES)
    if "samples" in table:
        render["samples"] = r.integer(table["samples"], "render.samples", 1, MAX_SAMPLES)
        if render["samples"] != 1 and render["method"] != "exact":
            r.fail("render.samples", table["samples"], f"sub-cell samples apply to method = 'exact' only, but "
                                                       f"render.method is {render['method']!r}; add "
                                                       f"method = \"exact\" to [render] or remove samples")
    if "bounces" in table:
        render["bounces"] = r.integer(table["bounces"], "render.bounces", 0, MAX_BOUNCES)
    last = max((kf["frame"] for t in tracks for kf in t["keyframes"]), default=0)
    if "frames" in table:
        frames = r.integer(table["frames"], "render.frames", 1, MAX_FRAMES)
        for t in tracks:
            for kf in t["keyframes"]:
                if kf["frame"] >= frames:
                    r.fail(kf["_key"], kf["frame"], f"is past the last frame (render.frames = {frames}, "
                                                    f"frames 0..{frames - 1})")
    else:
        frames = last + 1
    render["frames"] = frames
    for t in tracks:
        for kf in t["keyframes"]:
            del kf["_key"]
    return render


def _parse_camera(r: _Reader, data: Mapping, shape: tuple[int, ...]) -> dict | None:
    if "camera" not in data:
        return None
    table = r.table(data["camera"], "camera")
    if len(shape) != 3:
        r.fail("camera", table, f"a camera needs a 3D grid, but grid.shape = {list(shape)} is 2D")
    r.keys(table, "camera", CAMERA_KEYS, required=("position",))
    position = r.coords(table["position"], "camera.position", 3)
    look_at = (r.coords(table["look_at"], "camera.look_at", 3) if "look_at" in table
               else tuple(n / 2.0 for n in shape))
    up = r.coords(table["up"], "camera.up", 3) if "up" in table else CAMERA_DEFAULTS["up"]
    fov = r.number(table.get("fov_deg", CAMERA_DEFAULTS["fov_deg"]), "camera.fov_deg", 0.0, 180.0,
                   open_min=True, open_max=True)
    size = (r.int_vector(table["size"], "camera.size", 2, minimum=1, maximum=MAX_IMAGE_SIDE) if "size" in table
            else CAMERA_DEFAULTS["size"])
    view = np.subtract(look_at, position)
    if not np.any(view):
        r.fail("camera.look_at", list(look_at), f"must differ from camera.position = {list(position)}")
    if not np.any(up):
        r.fail("camera.up", list(up), "must not be the zero vector")
    if np.linalg.norm(np.cross(view, up)) <= 1e-9 * np.linalg.norm(view) * np.linalg.norm(up):
        r.fail("camera.up", list(up), "must not be parallel to the view direction look_at - position")
    return {"position": position, "look_at": look_at, "up": tuple(up), "fov_deg": fov, "size": tuple(size)}


# --------------------------------------------------------------------------- public


def parse_scene(data: Mapping, source: str = "<string>", base_dir=None) -> Scene:
    """Build a :class:`~warp_mas.scene.Scene` from a parsed scene table (a dict as from TOML).

    Parameters
    ----------
    data : mapping
        The scene file's top-level table.
    source : str, optional
        Name used in error messages and, when ``data`` has no ``name``, for the scene name
        (its file stem; ``"scene"`` for names in angle brackets such as ``"<string>"``).
    base_dir : str or os.PathLike, optional
        Folder that relative ``path`` values are resolved against (default: the working folder).

    Returns
    -------
    Scene
        ``objects`` holds the shape dataclasses, ``absorption`` is their rasterisation over the
        background, ``render`` the filled-in ``[render]`` table plus ``frames`` and
        ``background`` (the RGB of the background material), ``animation`` the tracks as
        ``{"object": int, "keyframes": [{"frame": int, "offset": tuple}, ...]}`` sorted by
        frame, and ``camera`` the filled-in ``[camera]`` dict (3D) or None.

    Raises
    ------
    SceneFileError
        A ``ValueError`` naming ``source``, the dotted key and the value; its subclasses are
        also ``TypeError`` (wrong type) or ``FileNotFoundError`` (a missing data file).
    """
    source = str(source)
    r = _Reader(source, Path(base_dir) if base_dir is not None else None)
    data = r.table(data, "<top level>", "a table of scene sections")
    r.keys(data, "", TOP_KEYS)
    default_name = "scene" if source.startswith("<") else Path(source).stem
    name = r.string(data.get("name", default_name), "name")
    if not name.strip():
        r.fail("name", name, "must not be empty")

    shape, voxel_size, origin = _parse_grid(r, data)
    ndim = len(shape)
    materials, albedos = _parse_materials(r, data)
    background = r.material(data["grid"].get("background", "empty"), "grid.background", materials)
    background_name = data["grid"].get("background", "empty")
    background_albedo = albedos[background_name] if isinstance(background_name, str) else (0.0, 0.0, 0.0)
    objects, object_albedos = _parse_objects(r, data, ndim, materials, albedos)
    lights = _parse_lights(r, data, shape)
    tracks = _parse_animation(r, data, len(objects), ndim)
    render = _parse_render(r, data, tracks)
    render["background"] = tuple(background)
    camera = _parse_camera(r, data, shape)

    absorption = rasterize(objects, shape, background)
    albedo = rasterize_albedo(objects, object_albedos, shape, background_albedo)
    try:
        return Scene(absorption=absorption, lights=lights, voxel_size=voxel_size, origin=origin, name=name,
                     objects=objects, render=render, animation=tracks, camera=camera, albedo=albedo)
    except (TypeError, ValueError) as exc:  # pragma: no cover - everything is checked above
        raise SceneFileError(f"{source}: {exc}", source) from exc


def loads_scene(text: str, source: str = "<string>", base_dir=None) -> Scene:
    """Parse a scene from TOML text; see :func:`parse_scene`."""
    if not isinstance(text, str):
        raise TypeError(f"text must be a str of TOML, got {type(text).__name__}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneFileError(f"{source}: invalid TOML: {exc}", str(source)) from None
    except RecursionError:
        raise SceneFileError(f"{source}: invalid TOML: arrays or tables nested too deeply", str(source)) from None
    return parse_scene(data, source=source, base_dir=base_dir)


def load_scene(path) -> Scene:
    """Read a TOML scene file; see ``docs/scene-files.md`` for the format.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.toml`` file. Relative ``path`` values inside it are resolved against its folder;
        the scene name defaults to the file stem.

    Returns
    -------
    Scene

    Raises
    ------
    SceneFileError
        A ``ValueError`` (see :func:`parse_scene`); TOML syntax errors name the line.
    """
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a str or os.PathLike, got {path!r}")
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise SceneFileNotFoundError(f"{source}: scene file not found", source)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneFileError(f"{source}: cannot read scene file: {exc}", source) from None
    return loads_scene(text, source=source, base_dir=path.parent)
