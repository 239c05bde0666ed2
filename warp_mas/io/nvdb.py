"""NanoVDB (``.nvdb``) files of 3D shading, through ``wp.Volume``.

The combined shading ``(nz, ny, nx, 3)`` becomes a dense NanoVDB grid: a ``Vec3f`` grid
(``channel="rgb"``) or a ``float`` grid of Rec. 709 luminance (``channel="luminance"``).
NanoVDB index ``(i, j, k)`` is world ``(x, y, z)``, so the array is transposed to
``(nx, ny, nz)`` order, and the index-to-world transform puts voxel centres at the cell centres
of ``docs/conventions.md``: world ``= origin + (index + 0.5) * voxel_size`` per axis, with ``origin``
reversed from array order ``(z, y, x)`` to ``(x, y, z)``. Voxels outside the grid (NanoVDB
pads to 8^3 leaves) hold the background value 0.
"""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np
import warp as wp

from .atomic import as_path, atomic_path

CHANNELS = ("rgb", "luminance")


class NvdbFileError(ValueError):
    """A ``.nvdb`` file that cannot be read: not NanoVDB, truncated, or damaged (bad header,
    compressed data or grid structure). The message names the file and what is wrong."""

    def __init__(self, path, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = str(path)

CODECS = ("zip", "none", "blosc")

#: Rec. 709 / sRGB luminance weights for linear RGB.
LUMINANCE_WEIGHTS = (0.2126, 0.7152, 0.0722)


@wp.kernel(enable_backward=False)
def _sample_vec3(volume: wp.uint64, out: wp.array4d(dtype=wp.float32)):
    z, y, x = wp.tid()
    v = wp.volume_lookup_v(volume, x, y, z)
    out[z, y, x, 0] = v[0]
    out[z, y, x, 1] = v[1]
    out[z, y, x, 2] = v[2]


@wp.kernel(enable_backward=False)
def _sample_float(volume: wp.uint64, out: wp.array3d(dtype=wp.float32)):
    z, y, x = wp.tid()
    out[z, y, x] = wp.volume_lookup_f(volume, x, y, z)


def _check_shape(shape, argument: str = "shape") -> tuple[int, int, int]:
    try:
        dims = tuple(int(n) for n in shape)
    except (TypeError, ValueError):
        raise TypeError(f"{argument} must be a sequence of 3 ints (nz, ny, nx), got {shape!r}") from None
    if len(dims) != 3 or min(dims) < 1:
        raise ValueError(f"{argument} must be 3 positive ints (nz, ny, nx), got {shape!r}")
    return dims


def _volume_array(result, channel: str) -> np.ndarray:
    """The shading as a dense array in NanoVDB ``(x, y, z)`` index order."""
    shading = getattr(result, "shading", None)
    if shading is None:
        raise TypeError(f"result must be a warp_mas Result with a shading array, got {type(result).__name__}")
    shading = np.asarray(shading)
    if shading.ndim != 4 or shading.shape[-1] != 3 or min(shading.shape[:-1]) < 1:
        raise ValueError(f"write_nvdb needs a 3D result with shading of shape (nz, ny, nx, 3), "
                         f"got shape {shading.shape}")
    shading = shading.astype(np.float32, copy=False)
    if channel == "luminance":
        dense = np.tensordot(shading, np.asarray(LUMINANCE_WEIGHTS, dtype=np.float32), axes=([-1], [0]))
        return np.ascontiguousarray(dense.transpose(2, 1, 0), dtype=np.float32)
    return np.ascontiguousarray(shading.transpose(2, 1, 0, 3), dtype=np.float32)


def _transform(result) -> tuple[tuple[float, float, float], float]:
    voxel_size = getattr(result, "voxel_size", 1.0)
    if isinstance(voxel_size, bool) or not isinstance(voxel_size, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(float(voxel_size)) and float(voxel_size) > 0):
        raise ValueError(f"result.voxel_size must be a finite number > 0, got {voxel_size!r}")
    voxel_size = float(voxel_size)
    origin = tuple(getattr(result, "origin", ()) or (0.0, 0.0, 0.0))
    if len(origin) != 3 or not all(math.isfinite(float(v)) for v in origin):
        raise ValueError(f"result.origin must be 3 finite numbers (z, y, x), got {origin!r}")
    z0, y0, x0 = (float(v) for v in origin)
    half = 0.5 * voxel_size
    return (x0 + half, y0 + half, z0 + half), voxel_size


#: Where NanoVDB's ``GridData`` keeps the grid name (256 bytes, NUL-terminated): after magic,
#: checksum, version, flags, grid index, grid count and grid size.
GRID_NAME_OFFSET = 40
GRID_NAME_BYTES = 256


def _check_name(name) -> bytes:
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty str, got {name!r}")
    data = name.encode("utf-8")
    if len(data) >= GRID_NAME_BYTES:
        raise ValueError(f"name must be shorter than {GRID_NAME_BYTES} bytes, got {len(data)}: {name!r}")
    return data


def _set_grid_name(volume, name: bytes) -> None:
    """Write ``name`` into the grid's header on its device (Warp's ``load_from_numpy`` leaves it
    empty; NanoVDB's checksum is off in these grids, so it stays valid)."""
    field = np.zeros(GRID_NAME_BYTES, np.uint8)
    field[:len(name)] = np.frombuffer(name, np.uint8)
    buffer = volume.array()
    wp.copy(buffer, wp.array(field, dtype=buffer.dtype, device=buffer.device), dest_offset=GRID_NAME_OFFSET,
            count=GRID_NAME_BYTES)


def write_nvdb(path, result, *, channel: str = "rgb", codec: str = "zip", name: str | None = None,
               device=None) -> Path:
    """Write the combined shading of a 3D result as a NanoVDB grid, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Ends in ``.nvdb``; its folder is created if missing.
    result : warp_mas.result.Result
        A 3D result (``shading`` of shape ``(nz, ny, nx, 3)``); ``voxel_size`` and ``origin``
        give the index-to-world transform.
    channel : {"rgb", "luminance"}, optional
        A ``Vec3f`` grid of the RGB shading, or a ``float`` grid of its Rec. 709 luminance.
    codec : {"zip", "none", "blosc"}, optional
        NanoVDB file compression; ``"blosc"`` needs the ``blosc`` package.
    name : str, optional
        The grid name; default ``"shading"`` (``channel="rgb"``) or ``"luminance"``.
    device : warp device, optional
        Where Warp builds the grid (default: Warp's default device).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError
        For a 2D result (naming its shape), an unknown channel or codec, or a bad suffix,
        before anything is written.
    """
    path = as_path(path)
    if path.suffix.lower() != ".nvdb":
        raise ValueError(f"path must end in .nvdb, got {str(path)!r}")
    if channel not in CHANNELS:
        raise ValueError(f"channel must be one of {CHANNELS}, got {channel!r}")
    if codec not in CODECS:
        raise ValueError(f"codec must be one of {CODECS}, got {codec!r}")
    if codec == "blosc":
        try:
            import blosc  # noqa: F401
        except ImportError:
            raise ModuleNotFoundError("codec='blosc' needs the 'blosc' package, which is not installed; "
                                      "use codec='zip'") from None
    name_bytes = _check_name(("shading" if channel == "rgb" else "luminance") if name is None else name)
    dense = _volume_array(result, channel)
    min_world, voxel_size = _transform(result)

    bg_value = (0.0, 0.0, 0.0) if channel == "rgb" else 0.0
    volume = wp.Volume.load_from_numpy(dense, min_world=min_world, voxel_size=voxel_size,
                                       bg_value=bg_value, device=device)
    _set_grid_name(volume, name_bytes)
    with atomic_path(path) as temp:
        volume.save_to_nvdb(str(temp), codec=codec)
    return path


def read_nvdb(path, shape, *, device=None) -> np.ndarray:
    """Load a ``.nvdb`` file and sample every voxel of a ``shape`` grid.

    Parameters
    ----------
    path : str or os.PathLike
        A file written by :func:`write_nvdb` (first grid used).
    shape : sequence of 3 int
        ``(nz, ny, nx)`` of the grid to sample (NanoVDB stores no dense extent).
    device : warp device, optional
        Where the grid is loaded and sampled (default: Warp's default device).

    Returns
    -------
    ndarray of float32
        ``(nz, ny, nx, 3)`` for a ``Vec3f`` grid, ``(nz, ny, nx)`` for a ``float`` grid, in
        array order (the inverse of the transpose in :func:`write_nvdb`).

    Raises
    ------
    NvdbFileError
        A ``ValueError`` naming the file and what is wrong with it (truncated, damaged, not
        NanoVDB, a grid type other than ``float`` and ``Vec3f``).
    warp_mas.memory.InsufficientMemoryError
        When ``shape`` asks for more memory than is available, before anything is read.
    """
    path = as_path(path)
    dims = _check_shape(shape)
    if not path.is_file():
        raise FileNotFoundError(f"no such NanoVDB file: {str(path)!r}")
    device = wp.get_device(device)
    from ..memory import require

    # the sampled array (Vec3f at most) on the device and its copy on the host
    require(math.prod(dims) * 3 * 4 * 2, f"read_nvdb with shape = {dims}", "pass the shape of the grid that "
            "was written (NanoVDB stores no dense extent), or read a smaller part", device=device)
    with open(path, "rb") as handle:
        data = handle.read()
    try:
        volume = wp.Volume.load_from_nvdb(data, device=device)
        type_str = volume.get_grid_info().type_str
    except (RuntimeError, struct.error, zlib.error, ValueError, IndexError, OverflowError, TypeError) as exc:
        raise NvdbFileError(path, f"not a readable NanoVDB file (truncated or damaged?): "
                                  f"{type(exc).__name__}: {exc}") from None
    if type_str == "Vec3f":
        out = wp.zeros(dims + (3,), dtype=wp.float32, device=device)
        wp.launch(_sample_vec3, dim=dims, inputs=[volume.id], outputs=[out], device=device)
    elif type_str == "float":
        out = wp.zeros(dims, dtype=wp.float32, device=device)
        wp.launch(_sample_float, dim=dims, inputs=[volume.id], outputs=[out], device=device)
    else:
        raise NvdbFileError(path, f"holds a {type_str!r} grid; read_nvdb reads 'float' and 'Vec3f' grids")
    return np.ascontiguousarray(out.numpy())
