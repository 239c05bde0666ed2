"""OpenEXR files of shading results: exact float32 round trips with the scene's metadata.

Layout (see ``docs/exr-layout.md`` for the measurements behind it):

* **2D** results: one single-part scanline file. The combined shading is the default layer
  (channels ``R``, ``G``, ``B``); each light's hard shading is a layer of its own
  (``light000.R``, ``light000.G``, ``light000.B``, ...). Row 0 of the array (``y = 0``) is the
  top scanline.
* **3D** results: a multi-part file with one part per z-slice, named ``slice0000``,
  ``slice0001``, ... in increasing ``z``; each part holds the same channels as a 2D file for
  its ``(ny, nx)`` slice, and the integer attribute ``warpmas_slice``.
* With diffuse interreflection (``propagate(..., bounces=N)``, ``N >= 1``) every part also
  holds the layers ``direct`` and ``indirect`` (``direct.R`` ...): the direct light and the
  reflected light, which add up to the default layer; ``warpmas_bounces`` says ``N``.

Every part carries the metadata as header attributes named ``warpmas_*``: ints and strings as
they are, the shape as a V2i/V3i, the origin as a V2d/V3d (exact doubles), and the voxel size and
the light lists as JSON strings (a plain float attribute would be stored as float32).

The OpenEXR 3.5 bindings write non-contiguous arrays wrong and modify header dicts in place,
so every array passed to them is made C-contiguous and every part gets a fresh header dict.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import OpenEXR

from .atomic import as_path, atomic_path

#: Compression names accepted by :func:`write_exr`, lower case, and their OpenEXR constants.
COMPRESSIONS = {
    "none": OpenEXR.NO_COMPRESSION,
    "rle": OpenEXR.RLE_COMPRESSION,
    "zips": OpenEXR.ZIPS_COMPRESSION,
    "zip": OpenEXR.ZIP_COMPRESSION,
    "piz": OpenEXR.PIZ_COMPRESSION,
    "pxr24": OpenEXR.PXR24_COMPRESSION,
    "b44": OpenEXR.B44_COMPRESSION,
    "b44a": OpenEXR.B44A_COMPRESSION,
    "dwaa": OpenEXR.DWAA_COMPRESSION,
    "dwab": OpenEXR.DWAB_COMPRESSION,
    "zstd": OpenEXR.ZSTD_COMPRESSION,
    "htj2k256": OpenEXR.HTJ2K256_COMPRESSION,
    "htj2k32": OpenEXR.HTJ2K32_COMPRESSION,
}

#: Compressions that give back exactly the values written (float32 and float16 alike).
#: ``pxr24`` rounds float32 to 24 bits; ``b44``/``b44a`` are lossy on half; ``dwaa``/``dwab``
#: are perceptual. ``zstd`` needs OpenEXR 3.5 or newer to read, ``htj2k*`` 3.4 or newer.
LOSSLESS = ("none", "rle", "zips", "zip", "piz", "zstd", "htj2k256", "htj2k32")

#: Largest finite float16; ``half=True`` clamps to ``[-HALF_MAX, HALF_MAX]``.
HALF_MAX = 65504.0

PREFIX = "warpmas_"
SLICE_PART = re.compile(r"^slice(\d+)$")
LIGHT_LAYER = re.compile(r"^light(\d+)$")
_JSON_KEYS = ("voxel_size", "light_positions", "light_colors", "light_intensities", "light_falloffs")


@dataclass
class ExrData:
    """What :func:`read_exr` returns.

    Attributes
    ----------
    shading : ndarray of float32, shape ``grid + (3,)``
        The combined shading.
    per_light : ndarray of float32, shape ``(n_lights,) + grid + (3,)``, or None
        Each light's hard shading, when the file has ``lightNNN`` layers.
    metadata : dict
        ``version``, ``shape``, ``ndim``, ``method``, ``combine``, ``samples``, ``voxel_size``,
        ``origin``, ``name``, ``n_lights``, ``light_positions``, ``light_colors``,
        ``light_intensities``, ``light_falloffs``, ``layout`` (``"single"`` or ``"slices"``),
        plus ``compression`` and ``half`` as found in the file. Files not written by warp-mas
        give only the last three (and ``layout``).
    """

    shading: np.ndarray
    per_light: np.ndarray | None
    metadata: dict = field(default_factory=dict)
    #: the ``direct`` and ``indirect`` layers (files of results with bounces), else None
    direct: np.ndarray | None = None
    indirect: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape without the RGB axis: ``(ny, nx)`` or ``(nz, ny, nx)``."""
        return tuple(self.shading.shape[:-1])

    @property
    def ndim(self) -> int:
        return self.shading.ndim - 1

    def __repr__(self) -> str:
        from ..describe import arrays_nbytes, nbytes_text, range_text, shape_text

        m = self.metadata
        n = len(self.per_light) if self.per_light is not None else m.get("n_lights", 0)
        settings = "".join(f", {k}={m[k]!r}" for k in ("method", "combine") if k in m)
        return (f"ExrData({m.get('name', '?')!r}, {shape_text(self.shape)} grid, {n} light(s){settings}, "
                f"shading {range_text(self.shading)}, layout={m.get('layout', '?')!r}, "
                f"{nbytes_text(arrays_nbytes(self.shading, self.per_light))})")

    @property
    def lights(self) -> list:
        """The file's lights as :class:`warp_mas.scene.PointLight` objects (empty if unknown)."""
        from ..scene import PointLight

        m = self.metadata
        keys = ("light_positions", "light_colors", "light_intensities", "light_falloffs")
        if not all(k in m for k in keys):
            return []
        return [PointLight(position=p, color=c, intensity=i, falloff=f)
                for p, c, i, f in zip(*(m[k] for k in keys))]


# --------------------------------------------------------------------------------------------
# Validation: everything is checked, and every array prepared, before a file is touched.


def _check_flag(value, argument: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{argument} must be True or False, got {value!r}")
    return bool(value)


def _finite_floats(values, argument: str) -> list[float]:
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise ValueError(f"{argument} must be a sequence of numbers, got {values!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{argument} must be finite, got {values!r}")
    return out


def _shading_array(result) -> np.ndarray:
    shading = getattr(result, "shading", None)
    if shading is None:
        raise TypeError(f"result must be a warp_mas Result with a shading array, got {type(result).__name__}")
    shading = np.asarray(shading)
    if not (np.issubdtype(shading.dtype, np.floating) or np.issubdtype(shading.dtype, np.integer)):
        raise ValueError(f"result.shading must be a float array, got dtype {shading.dtype}")
    if shading.ndim not in (3, 4) or shading.shape[-1] != 3 or min(shading.shape[:-1]) < 1:
        raise ValueError(f"result.shading must have shape (ny, nx, 3) or (nz, ny, nx, 3), got {shading.shape}")
    return np.ascontiguousarray(shading, dtype=np.float32)


def _per_light_array(result, shape: tuple[int, ...]) -> np.ndarray:
    per_light = getattr(result, "per_light", None)
    if per_light is None:
        raise ValueError("result.per_light is None; pass per_light=False to write only the combined shading")
    per_light = np.asarray(per_light)
    if not (np.issubdtype(per_light.dtype, np.floating) or np.issubdtype(per_light.dtype, np.integer)):
        raise ValueError(f"result.per_light must be a float array, got dtype {per_light.dtype}")
    if per_light.ndim != len(shape) + 1 or per_light.shape[1:] != shape or per_light.shape[0] < 1:
        raise ValueError(f"result.per_light must have shape (n_lights,) + {shape} with n_lights >= 1, "
                         f"got {per_light.shape}")
    return np.ascontiguousarray(per_light, dtype=np.float32)


def _metadata(result, grid: tuple[int, ...], n_layers: int | None) -> dict:
    """The metadata of ``result``, as plain Python values (validated)."""
    from .. import __version__

    ndim = len(grid)
    meta = {"version": str(__version__), "shape": tuple(int(n) for n in grid), "ndim": ndim}
    for key in ("method", "combine", "name"):
        value = getattr(result, key, None)
        if not isinstance(value, str):
            raise TypeError(f"result.{key} must be a str, got {value!r}")
        meta[key] = value
    samples = getattr(result, "samples", 1)
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"result.samples must be an int >= 1, got {samples!r}")
    meta["samples"] = int(samples)
    voxel_size = getattr(result, "voxel_size", 1.0)
    if isinstance(voxel_size, bool) or not isinstance(voxel_size, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(float(voxel_size)) and float(voxel_size) > 0):
        raise ValueError(f"result.voxel_size must be a finite number > 0, got {voxel_size!r}")
    meta["voxel_size"] = float(voxel_size)
    origin = tuple(getattr(result, "origin", ()) or ())
    if len(origin) not in (0, ndim):
        raise ValueError(f"result.origin must have {ndim} components (or none), got {origin!r}")
    meta["origin"] = tuple(_finite_floats(origin, "result.origin")) if origin else (0.0,) * ndim

    lights = list(getattr(result, "lights", None) or [])
    if n_layers is not None and len(lights) != n_layers:
        raise ValueError(f"result.lights has {len(lights)} lights but result.per_light has {n_layers} layers")
    positions, colors, intensities, falloffs = [], [], [], []
    for k, light in enumerate(lights):
        position = _finite_floats(getattr(light, "position", ()), f"result.lights[{k}].position")
        if len(position) != ndim:
            raise ValueError(f"result.lights[{k}].position must have {ndim} components, got {light.position!r}")
        color = _finite_floats(getattr(light, "color", ()), f"result.lights[{k}].color")
        if len(color) != 3:
            raise ValueError(f"result.lights[{k}].color must have 3 components, got {light.color!r}")
        positions.append(position)
        colors.append(color)
        intensities.append(_finite_floats([getattr(light, "intensity", 1.0)], f"result.lights[{k}].intensity")[0])
        falloffs.append(str(getattr(light, "falloff", "none")))
    meta.update(n_lights=len(lights), light_positions=positions, light_colors=colors,
                light_intensities=intensities, light_falloffs=falloffs)
    return meta


def _header_attributes(meta: dict) -> dict:
    """Metadata as OpenEXR header attributes, in the types the bindings write exactly."""
    attrs = {}
    for key, value in meta.items():
        name = PREFIX + key
        if key == "shape":
            attrs[name] = np.array(value, dtype=np.int32)  # V2i / V3i
        elif key == "origin":
            attrs[name] = np.array(value, dtype=np.float64)  # V2d / V3d
        elif key in _JSON_KEYS:
            attrs[name] = json.dumps(value)
        elif isinstance(value, (int, str)):
            attrs[name] = value
        else:  # pragma: no cover - guarded by _metadata
            raise TypeError(f"no header attribute type for {key}={value!r}")
    return attrs


def _pixels(array: np.ndarray, half: bool) -> np.ndarray:
    """A C-contiguous float32 array, or float16 clamped to +-HALF_MAX (NaN stays NaN)."""
    if half:
        return np.ascontiguousarray(np.clip(array, -HALF_MAX, HALF_MAX).astype(np.float16))
    return np.ascontiguousarray(array, dtype=np.float32)


#: The layers of a result with bounces, and the Result attributes they come from.
BOUNCE_LAYERS = {"direct": "direct_shading", "indirect": "indirect_shading"}


def _bounce_layers(result, shape: tuple[int, ...]) -> dict | None:
    """``{"direct": ..., "indirect": ...}`` for a result with bounces, else None."""
    if not getattr(result, "bounces", 0):
        return None
    out = {}
    for layer, attr in BOUNCE_LAYERS.items():
        value = np.asarray(getattr(result, attr))
        if value.shape != shape:
            raise ValueError(f"result.{attr} must have shape {shape}, got {value.shape}")
        out[layer] = np.ascontiguousarray(value, dtype=np.float32)
    return out


def _channels(shading: np.ndarray, per_light: np.ndarray | None, half: bool, extra: dict | None = None) -> dict:
    channels = {"RGB": _pixels(shading, half)}
    for name, value in (extra or {}).items():
        channels[name] = _pixels(value, half)
    if per_light is not None:
        width = max(3, len(str(per_light.shape[0] - 1)))
        for k in range(per_light.shape[0]):
            channels[f"light{k:0{width}d}"] = _pixels(per_light[k], half)
    return channels


def _part_header(attrs: dict, compression: str, extra: dict | None = None) -> dict:
    header = {"compression": COMPRESSIONS[compression], "type": OpenEXR.scanlineimage}
    header.update(attrs)
    header.update(extra or {})
    return header


def write_exr(path, result, *, per_light: bool | None = None, half: bool = False, compression: str = "zip") -> Path:
    """Write a shading result to an OpenEXR file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Ends in ``.exr``; its folder is created if missing.
    result : warp_mas.result.Result
        A 2D or 3D result; only ``shading``, ``per_light`` and the metadata fields are used.
    per_light : bool, optional
        Also write each light's hard shading as a layer ``lightNNN``. Default: when the result
        has them (``propagate(..., per_light=False)`` keeps only the combined shading).
    half : bool, optional
        Store float16 (values clamped to ``+-65504`` instead of overflowing to inf) instead of
        float32. Half is about 2x smaller and loses precision.
    compression : str, optional
        One of :data:`COMPRESSIONS`; the default ``"zip"`` is lossless and readable everywhere.
        Only the names in :data:`LOSSLESS` round-trip exactly.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError, TypeError
        For an invalid argument (naming it and its value), before anything is written.
    """
    path = as_path(path)
    if path.suffix.lower() != ".exr":
        raise ValueError(f"path must end in .exr, got {str(path)!r}")
    if not isinstance(compression, str) or compression.lower() not in COMPRESSIONS:
        raise ValueError(f"compression must be one of {tuple(COMPRESSIONS)}, got {compression!r}")
    compression = compression.lower()
    if per_light is None:
        per_light = getattr(result, "per_light", None) is not None
    per_light = _check_flag(per_light, "per_light")
    half = _check_flag(half, "half")

    shading = _shading_array(result)
    grid = shading.shape[:-1]
    layers = _per_light_array(result, shading.shape) if per_light else None
    bounced = _bounce_layers(result, shading.shape)
    meta = _metadata(result, grid, None if layers is None else layers.shape[0])
    if bounced is not None:
        meta["bounces"] = int(result.bounces)

    if len(grid) == 2:
        meta["layout"] = "single"
        attrs = _header_attributes(meta)
        exr = OpenEXR.File(_part_header(attrs, compression), _channels(shading, layers, half, bounced))
    else:
        meta["layout"] = "slices"
        attrs = _header_attributes(meta)
        width = max(4, len(str(grid[0] - 1)))
        parts = []
        for z in range(grid[0]):
            channels = _channels(shading[z], None if layers is None else layers[:, z], half,
                                 None if bounced is None else {k: v[z] for k, v in bounced.items()})
            header = _part_header(attrs, compression, {PREFIX + "slice": z})
            parts.append(OpenEXR.Part(header, channels, f"slice{z:0{width}d}"))
        exr = OpenEXR.File(parts)

    with atomic_path(path) as temp:
        exr.write(str(temp))
    return path


def write_image_exr(path, image, *, attributes: dict | None = None, compression: str = "zip") -> Path:
    """Write one linear HDR RGB image ``(h, w, 3)`` (a camera view) as float32 EXR, atomically.

    ``attributes`` are extra string/int header attributes, stored with the ``warpmas_`` prefix.
    """
    path = as_path(path)
    if path.suffix.lower() != ".exr":
        raise ValueError(f"path must end in .exr, got {str(path)!r}")
    if not isinstance(compression, str) or compression.lower() not in COMPRESSIONS:
        raise ValueError(f"compression must be one of {tuple(COMPRESSIONS)}, got {compression!r}")
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[-1] != 3 or min(image.shape[:2]) < 1:
        raise ValueError(f"image must have shape (h, w, 3), got {image.shape}")
    from .. import __version__

    extra = {PREFIX + "version": __version__, PREFIX + "kind": "view"}
    for key, value in (attributes or {}).items():
        if not isinstance(value, (str, int)) or isinstance(value, bool):
            raise TypeError(f"attributes[{key!r}] must be a str or int, got {value!r}")
        extra[PREFIX + key] = value
    exr = OpenEXR.File(_part_header({}, compression.lower(), extra), {"RGB": _pixels(image, False)})
    with atomic_path(path) as temp:
        exr.write(str(temp))
    return path


# --------------------------------------------------------------------------------------------
# Reading


class ExrFileError(ValueError):
    """An EXR file that cannot be read back: not OpenEXR, truncated or damaged, or with a
    warp-mas layout or metadata that does not add up. The message names the file and what is
    wrong; ``path`` is the file."""

    def __init__(self, path, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = str(path)


def _json_attribute(path, name: str, value):
    if not isinstance(value, str):
        raise ExrFileError(path, f"metadata {name} must be a JSON string, got {type(value).__name__}")
    try:
        return json.loads(value)
    except (ValueError, RecursionError) as exc:
        raise ExrFileError(path, f"metadata {name} is not valid JSON ({exc})") from None


def _numbers(path, name: str, value, kind=float, length=None) -> tuple:
    try:
        out = tuple(kind(v) for v in (np.asarray(value).ravel() if not isinstance(value, list) else value))
    except (TypeError, ValueError, OverflowError):
        raise ExrFileError(path, f"metadata {name} must be a list of numbers, got {_short(value)}") from None
    if length is not None and len(out) not in length:
        raise ExrFileError(path, f"metadata {name} must have {' or '.join(map(str, length))} components, "
                                 f"got {_short(value)}")
    if kind is float and not all(math.isfinite(v) for v in out):
        raise ExrFileError(path, f"metadata {name} must be finite, got {_short(value)}")
    return out


def _short(value) -> str:
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - damaged attributes can fail to print
        return f"<an unprintable {type(value).__name__}>"
    return text if len(text) <= 80 else text[:75] + " ..."


def _parse_attributes(header: dict, path="<exr>") -> dict:
    """The ``warpmas_*`` attributes of a part header as plain values, checked."""
    meta = {}
    for name, value in header.items():
        if not name.startswith(PREFIX):
            continue
        key = name[len(PREFIX):]
        if key == "slice":
            continue
        if key in _JSON_KEYS:
            value = _json_attribute(path, name, value)
            if key in ("light_positions", "light_colors"):
                if not isinstance(value, list):
                    raise ExrFileError(path, f"metadata {name} must be a list of points, got {_short(value)}")
                value = [_numbers(path, name, item, length=(2, 3) if key == "light_positions" else (3,))
                         for item in value]
            elif key == "light_intensities":
                if not isinstance(value, list):
                    raise ExrFileError(path, f"metadata {name} must be a list of numbers, got {_short(value)}")
                value = list(_numbers(path, name, value))
            elif key == "light_falloffs":
                if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                    raise ExrFileError(path, f"metadata {name} must be a list of strings, got {_short(value)}")
            elif key == "voxel_size":
                (value,) = _numbers(path, name, [value] if not isinstance(value, list) else value, length=(1,))
        elif key == "shape":
            value = _numbers(path, name, value, kind=int, length=(2, 3))
        elif key == "origin":
            value = _numbers(path, name, value, length=(2, 3))
        elif key in ("ndim", "samples", "n_lights"):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ExrFileError(path, f"metadata {name} must be an integer, got {_short(value)}")
        meta[key] = value
    if "ndim" in meta and meta["ndim"] not in (2, 3):
        raise ExrFileError(path, f"metadata {PREFIX}ndim must be 2 or 3, got {meta['ndim']!r}")
    return meta


def _compression_name(header: dict) -> str | None:
    value = header.get("compression")
    for name, constant in COMPRESSIONS.items():
        if value == constant:
            return name
    return None if value is None else str(value)


def _channels_of(path, part, where: str) -> dict:
    try:
        channels = part.channels
    except Exception as exc:  # noqa: BLE001 - the bindings raise assorted errors on damaged data
        raise ExrFileError(path, f"{where}: cannot read the pixels ({type(exc).__name__}: {exc})") from None
    if not channels:
        raise ExrFileError(path, f"{where} has no readable channels (truncated or damaged pixel data)")
    return channels


def _layers(channels: dict, where: str, path="<exr>") -> tuple[np.ndarray, list[np.ndarray], bool]:
    """The ``RGB`` pixels and the ``lightNNN`` layers (in index order) of one part."""
    if "RGB" in channels:
        rgb = channels["RGB"].pixels
    elif "RGBA" in channels:
        rgb = channels["RGBA"].pixels[..., :3]
    else:
        raise ExrFileError(path, f"{where} has no R, G, B channels (channels: {sorted(channels)})")
    if rgb is None or rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ExrFileError(path, f"{where}: the RGB pixels have shape {getattr(rgb, 'shape', None)}, not (h, w, 3)")
    half = rgb.dtype == np.float16
    lights = sorted((int(m.group(1)), key) for key in channels if (m := LIGHT_LAYER.match(key)))
    layers = []
    for _, key in lights:
        pixels = channels[key].pixels
        if pixels is None or pixels.ndim != 3 or pixels.shape[-1] < 3 or pixels.shape[:2] != rgb.shape[:2]:
            raise ExrFileError(path, f"{where} layer {key!r} is not an RGB layer of the image's size "
                                     f"(shape {getattr(pixels, 'shape', None)})")
        layers.append(np.asarray(pixels[..., :3], dtype=np.float32))
    return np.asarray(rgb, dtype=np.float32), layers, half


def _slice_order(path, parts: list, names: list[str]) -> list[int]:
    """Part indices in increasing slice index; every part must be a slice, indices 0..n-1."""
    indices = []
    for k, part in enumerate(parts):
        header = part.header
        if PREFIX + "slice" in header:
            index = header[PREFIX + "slice"]
            if isinstance(index, bool) or not isinstance(index, int):
                raise ExrFileError(path, f"part {k} has a non-integer {PREFIX}slice = {_short(index)}")
        else:
            match = SLICE_PART.match(names[k] or "")
            if match is None:
                raise ExrFileError(path, f"the metadata says a volume ({PREFIX}ndim = 3), but part {k} "
                                         f"({names[k]!r}) is not a slice (sliceNNNN, with {PREFIX}slice)")
            index = int(match.group(1))
        indices.append(int(index))
    if sorted(indices) != list(range(len(parts))):
        raise ExrFileError(path, f"the slice indices {sorted(indices)[:10]} are not 0..{len(parts) - 1}")
    return sorted(range(len(parts)), key=lambda k: indices[k])


def _pixel_bytes(header: dict) -> int:
    """Bytes the bindings allocate for one part, from its header: data window x channels x 4."""
    lo, hi = (np.asarray(v, dtype=np.int64).ravel() for v in header["dataWindow"])
    width, height = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
    if width < 1 or height < 1:
        raise ValueError(f"an empty data window {lo.tolist()}..{hi.tolist()}")
    return width * height * max(1, len(header.get("channels", ()))) * 4


def _check_pixel_memory(path) -> None:
    """Read the headers only, and refuse a file whose data windows claim more memory than there
    is (a damaged header can claim gigapixels) before the pixels are read."""
    from ..memory import InsufficientMemoryError, require

    try:
        headers = [part.header for part in OpenEXR.File(str(path), header_only=True).parts]
        needed = 2 * sum(_pixel_bytes(h) for h in headers)  # the bindings' arrays and our float32 copy
    except Exception as exc:  # noqa: BLE001 - RuntimeError, UnicodeDecodeError, KeyError, ... on damage
        raise ExrFileError(path, f"not a readable OpenEXR file (truncated or damaged?): "
                                 f"{type(exc).__name__}: {_short(exc)}") from None
    try:
        require(needed, "reading the pixels its header declares", "the file is damaged, or too large for this machine",
                host=True)
    except InsufficientMemoryError as exc:
        raise ExrFileError(path, str(exc)) from None


def read_exr(path) -> ExrData:
    """Read a file written by :func:`write_exr` (or any RGB EXR) back into arrays.

    Parameters
    ----------
    path : str or os.PathLike
        An OpenEXR file. A file whose parts are all named ``sliceNNNN`` (or whose metadata says
        ``ndim = 3``) is read as a volume, parts ordered by slice index.

    Returns
    -------
    ExrData
        float32 arrays (half files are widened) and the metadata.

    Raises
    ------
    FileNotFoundError
        No such file.
    ExrFileError
        A ``ValueError`` naming the file and what is wrong: not an OpenEXR file, truncated or
        damaged data, or a warp-mas layout or metadata that does not match the pixels.
    """
    path = as_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such EXR file: {str(path)!r}")
    _check_pixel_memory(path)
    try:
        exr = OpenEXR.File(str(path))
        parts = list(exr.parts)
    except Exception as exc:  # noqa: BLE001 - RuntimeError, UnicodeDecodeError, ... from the bindings
        raise ExrFileError(path, f"not a readable OpenEXR file (truncated or damaged?): "
                                 f"{type(exc).__name__}: {exc}") from None
    if not parts:
        raise ExrFileError(path, "holds no image parts (truncated or damaged)")
    first = parts[0].header
    meta = _parse_attributes(first, path)

    names = [p.header.get("name", "") or "" for p in parts]
    sliced = meta.get("ndim") == 3 or (len(parts) > 1 and all(SLICE_PART.match(n) for n in names))
    if sliced:
        order = _slice_order(path, parts, names)
        channels = [_channels_of(path, parts[k], f"part {names[k]!r}") for k in order]
        read = [_layers(c, f"part {names[k]!r}", path) for c, k in zip(channels, order)]
        shapes = {r[0].shape for r in read}
        if len(shapes) != 1:
            raise ExrFileError(path, f"the slices have different sizes {sorted(shapes)}")
        bounce = {name: np.stack([_bounce_layer(c, name) for c in channels])
                  for name in BOUNCE_LAYERS if name in channels[0]}
        shading = np.ascontiguousarray(np.stack([r[0] for r in read]))
        counts = {len(r[1]) for r in read}
        if len(counts) != 1:
            raise ExrFileError(path, f"the slices hold different numbers of light layers {sorted(counts)}")
        n = counts.pop()
        per_light = np.ascontiguousarray(np.stack([np.stack(r[1]) for r in read], axis=1)) if n else None
        half = read[0][2]
        meta.setdefault("layout", "slices")
    else:
        if len(parts) > 1:
            raise ExrFileError(path, f"has {len(parts)} parts that are not named slice0000, slice0001, ...; "
                                     f"cannot tell which holds the shading")
        if meta.get("ndim", 2) != 2:  # pragma: no cover - ndim 3 is read as slices above
            raise ExrFileError(path, f"metadata says ndim = {meta['ndim']} but the file is one 2D image")
        channels = _channels_of(path, parts[0], "the image")
        rgb, layers, half = _layers(channels, "the image", path)
        bounce = {name: _bounce_layer(channels, name) for name in BOUNCE_LAYERS if name in channels}
        shading = np.ascontiguousarray(rgb)
        per_light = np.ascontiguousarray(np.stack(layers)) if layers else None
        meta.setdefault("layout", "single")
    meta["compression"] = _compression_name(first)
    meta["half"] = bool(half)
    if "shape" in meta and tuple(meta["shape"]) != shading.shape[:-1]:
        raise ExrFileError(path, f"metadata says shape {meta['shape']} but the pixels have shape {shading.shape[:-1]}")
    if per_light is not None and "n_lights" in meta and meta["n_lights"] != per_light.shape[0]:
        raise ExrFileError(path, f"metadata says {meta['n_lights']} lights but the file has {per_light.shape[0]} "
                                 f"light layers")
    lists = [k for k in ("light_positions", "light_colors", "light_intensities", "light_falloffs") if k in meta]
    if "n_lights" in meta and any(len(meta[k]) != meta["n_lights"] for k in lists):
        raise ExrFileError(path, f"metadata light lists do not all hold n_lights = {meta['n_lights']} entries")
    return ExrData(shading=shading, per_light=per_light, metadata=meta,
                   direct=bounce.get("direct"), indirect=bounce.get("indirect"))


def _bounce_layer(channels: dict, name: str) -> np.ndarray:
    return np.ascontiguousarray(channels[name].pixels[..., :3], dtype=np.float32)
