"""OpenVDB (``.vdb``) files of a result, for Blender, Houdini and other volume tools.

The grids, all on one transform:

- ``shading``: ``Vec3s``, the combined linear RGB shading (vector type ``invariant``);
- ``density``: ``float`` fog volume, from the absorption when it is given: the mean over the RGB
  channels of the extinction ``sigma = -ln(1 - a)``, per world unit (``sigma / voxel_size``), so
  that a renderer's volume shader attenuates as the grid does; opaque cells get
  ``OPAQUE_DENSITY`` cell lengths' worth;
- ``shading_light<k>``: ``Vec3s``, light ``k``'s own hard shading, when ``per_light=True``;
- any further grids passed in ``grids`` (e.g. an indirect-light field), by name.

Index ``(i, j, k)`` is ``(x, y, z)``: the ``(nz, ny, nx)`` arrays are transposed. Voxel centres sit
at the cell centres: world ``= origin + (index + 0.5) * voxel_size`` per axis, ``origin``
reversed from array order ``(z, y, x)`` to ``(x, y, z)``. A 2D result becomes a one-voxel-thick
slab at ``k = 0``. Voxels that are 0 in every component are inactive (the background).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .atomic import as_path, atomic_write
from .vdb_format import CODECS, Grid, write_vdb_grids

#: Extinction of an opaque cell in the ``density`` grid, per cell length: a transmittance of
#: ``exp(-20)`` (2e-9) across one cell.
OPAQUE_DENSITY = 20.0


def _index_order(array: np.ndarray, ndim: int) -> np.ndarray:
    """A grid-shaped array (2D or 3D, with or without a trailing RGB axis) in ``(i, j, k) =
    (x, y, z)`` order, 3D."""
    array = np.asarray(array, dtype=np.float32)
    if ndim == 2:
        array = array[None]
    axes = (2, 1, 0) + tuple(range(3, array.ndim))
    return np.ascontiguousarray(array.transpose(axes))


def density_of(absorption: np.ndarray, voxel_size: float) -> np.ndarray:
    """The ``density`` grid's values in array order: mean RGB extinction per world unit."""
    a = np.asarray(absorption, dtype=np.float64)
    with np.errstate(divide="ignore"):
        sigma = np.where(a >= 1.0, OPAQUE_DENSITY, -np.log1p(-np.minimum(a, 1.0)))
    return (np.minimum(sigma, OPAQUE_DENSITY).mean(axis=-1) / voxel_size).astype(np.float32)


def _transform(result) -> tuple[float, tuple[float, float, float]]:
    voxel_size = float(result.voxel_size)
    if not (math.isfinite(voxel_size) and voxel_size > 0):
        raise ValueError(f"result.voxel_size must be finite and > 0, got {result.voxel_size!r}")
    origin = tuple(float(v) for v in (result.origin or (0.0,) * result.ndim))
    if len(origin) != result.ndim or not all(math.isfinite(v) for v in origin):
        raise ValueError(f"result.origin must hold {result.ndim} finite numbers, got {result.origin!r}")
    xyz = origin[::-1] + (0.0,) * (3 - len(origin))
    return voxel_size, tuple(v + 0.5 * voxel_size for v in xyz)


def vdb_grids(result, *, absorption=None, per_light: bool = False, grids=None) -> list[Grid]:
    """The grids :func:`write_vdb` writes, validated, in file order."""
    shading = getattr(result, "shading", None)
    if shading is None or not hasattr(result, "ndim"):
        raise TypeError(f"result must be a warp_mas Result, got {type(result).__name__}")
    shape = tuple(result.shape)
    ndim = result.ndim
    out = [Grid("shading", _index_order(shading, ndim), vector_type="invariant")]
    if absorption is not None:
        a = np.asarray(absorption, dtype=np.float32)
        if a.shape != shape + (3,):
            raise ValueError(f"absorption must have the result's shape {shape + (3,)}, got {a.shape}")
        if not np.all(np.isfinite(a)) or a.min() < 0.0 or a.max() > 1.0:
            raise ValueError("absorption must be finite and in [0, 1]")
        out.append(Grid("density", _index_order(density_of(a, float(result.voxel_size)), ndim),
                        grid_class="fog volume"))
    if not isinstance(per_light, bool):
        raise TypeError(f"per_light must be True or False, got {per_light!r}")
    if per_light:
        if result.per_light is None:
            raise ValueError("per_light=True needs a result with per-light shading; this one was computed "
                             "with propagate(..., per_light=False)")
        for k, light in enumerate(np.asarray(result.per_light)):
            out.append(Grid(f"shading_light{k}", _index_order(light, ndim), vector_type="invariant"))
    if grids is not None:
        if not isinstance(grids, dict):
            raise TypeError(f"grids must be a dict of name -> array, got {type(grids).__name__}")
        for name, values in grids.items():
            values = np.asarray(values, dtype=np.float32)
            if values.shape not in (shape, shape + (3,)):
                raise ValueError(f"grids[{name!r}] must have shape {shape} or {shape + (3,)}, got {values.shape}")
            out.append(Grid(name, _index_order(values, ndim), vector_type="invariant" if values.ndim > ndim else None))
    names = [g.name for g in out]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise ValueError(f"grids: names {duplicated} are used twice")
    return out


def write_vdb(path, result, *, absorption=None, per_light: bool = False, grids=None,
              compression: str = "zip") -> Path:
    """Write a result as an OpenVDB file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Ends in ``.vdb``; its folder is created if missing.
    result : warp_mas.Result
        2D or 3D; ``voxel_size`` and ``origin`` give the transform.
    absorption : array_like, optional
        The scene's absorption (``scene.absorption``, grid shape + (3,)): adds the ``density``
        fog volume.
    per_light : bool, optional
        Add one ``shading_light<k>`` grid per light.
    grids : dict of str to array_like, optional
        More grids by name, each grid-shaped (float) or grid-shaped + (3,) (Vec3s).
    compression : {"zip", "none"}, optional
        zlib per value block, or none; both with active-mask compression (inactive voxels are
        not stored).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError, TypeError
        Naming the argument and value, before anything is written.

    Examples
    --------
    >>> wm.write_vdb("out/room.vdb", result, absorption=scene.absorption)  # doctest: +SKIP
    """
    path = as_path(path)
    if path.suffix.lower() != ".vdb":
        raise ValueError(f"path must end in .vdb, got {str(path)!r}")
    if compression not in CODECS:
        raise ValueError(f"compression must be one of {tuple(CODECS)}, got {compression!r}")
    voxel_size, translation = _transform(result)
    grid_list = vdb_grids(result, absorption=absorption, per_light=per_light, grids=grids)
    from .. import __version__

    with atomic_write(path, "wb") as handle:
        write_vdb_grids(handle, grid_list, voxel_size, translation, compression,
                        file_metadata={"creator": f"warp-mas {__version__}", "scene": str(result.name)})
    return path
