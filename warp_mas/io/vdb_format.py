"""The OpenVDB ``.vdb`` file format, written from its public specification (file version 224).

Only what warp-mas writes is covered: ``float`` and ``Vec3s`` grids on the standard
``Tree_<type>_5_4_3`` tree (a root table of 4096^3 internal nodes, each of 32^3 children; 128^3
internal nodes of 16^3 children; 8^3 leaves), a uniform-scale-and-translate transform, string,
bool, int64 and vec3i metadata, and the ``none`` and ``zip`` (zlib) codecs with active-mask
compression. Nothing here depends on warp-mas: :func:`write_vdb_grids` takes dense arrays.

Layout of a file (all numbers little-endian)::

    header     int64 magic 0x56444220 ("VDB "), uint32 file version, uint32 library major,
               uint32 library minor, uint8 has-grid-offsets (1), 36 ASCII chars of UUID
    metadata   the file's metadata map (uint32 count, then name, type name, sized value)
    uint32     number of grids, then for each grid:
      descriptor   name, tree type name, instance parent name (strings: uint32 size + bytes);
                   int64 offsets of the grid data, of its leaf buffers and of its end
      grid         uint32 compression flags, metadata map, transform (map type name + data),
                   topology (int32 buffer count 1, root: background value, uint32 tile count 0,
                   uint32 child count, then per child: int32[3] origin and its topology),
                   leaf buffers (per leaf, in topology order: value mask, then values)

An internal node's topology is its child mask and value mask (one bit per child slot), then its
table of tile values (all inactive background here), then its children. A leaf's topology is its
value mask; its buffer repeats the mask and holds the values. With active-mask compression a
node stores only its active values (inactive ones are the background, 0), behind a one-byte
flag (0). The zip codec stores each value block as an int64 byte count and zlib data, or a
negative count and raw bytes where zlib would not make it smaller.

Index space: voxel ``(i, j, k)`` has its centre at index coordinate ``(i, j, k)``, and the
transform maps index to world by ``world = index * voxel_size + translation``.
"""

from __future__ import annotations

import io
import struct
import uuid
import zlib
from dataclasses import dataclass, field

import numpy as np

MAGIC = 0x56444220
#: File format 224 (OpenVDB 6 and later: per-grid compression, node-mask compression, multi-pass
#: I/O); read by OpenVDB 6 to 12, Blender, Houdini.
FILE_VERSION = 224
#: The library version recorded in the header: the OpenVDB release whose reader the files are
#: tested against (Debian's python3-openvdb).
LIBRARY_VERSION = (10, 0)

COMPRESS_ZIP = 0x1
COMPRESS_ACTIVE_MASK = 0x2
CODECS = {"none": COMPRESS_ACTIVE_MASK, "zip": COMPRESS_ZIP | COMPRESS_ACTIVE_MASK}
#: Per-node flag: inactive values are the background, only active values are stored.
NO_MASK_OR_INACTIVE_VALS = 0

#: Log2 of the node sizes of the standard tree, leaf first: leaf 8^3, internal 16^3 and 32^3.
LOG2_DIMS = (3, 4, 5)
LEAF_DIM = 1 << LOG2_DIMS[0]
LEAF_VOXELS = LEAF_DIM**3
#: Index extent of a node at each level (leaf, lower internal, upper internal): 8, 128, 4096.
SPANS = (1 << 3, 1 << 7, 1 << 12)

VALUE_TYPES = {1: ("float", "<f4"), 3: ("vec3s", "<f4")}
GRID_CLASSES = ("unknown", "fog volume", "level set", "staggered")
VECTOR_TYPES = ("invariant", "covariant", "covariant normalize", "contravariant relative",
                "contravariant absolute")


@dataclass
class Grid:
    """One grid to write: dense values in ``(i, j, k)`` index order.

    Parameters
    ----------
    name : str
    values : ndarray of float32
        ``(ni, nj, nk)`` for a float grid or ``(ni, nj, nk, 3)`` for a Vec3s grid; voxel
        ``values[i, j, k]`` is index ``(i, j, k)``. Voxels equal to the background 0 (in every
        component) are inactive; leaves and nodes without an active voxel are not stored.
    grid_class : str
        OpenVDB grid class: ``"fog volume"`` for densities, ``"unknown"`` otherwise.
    vector_type : str or None
        For Vec3s grids: how the vectors transform (``"invariant"`` for colours).
    metadata : dict
        Extra grid metadata: str, bool, int, or 3 ints (stored as string, bool, int64, vec3i).
    """

    name: str
    values: np.ndarray
    grid_class: str = "unknown"
    vector_type: str | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"grid name must be a non-empty str, got {self.name!r}")
        values = np.asarray(self.values)
        if values.ndim == 3:
            components = 1
        elif values.ndim == 4 and values.shape[-1] == 3:
            components = 3
        else:
            raise ValueError(f"grid {self.name!r}: values must have shape (ni, nj, nk) or (ni, nj, nk, 3), "
                             f"got {values.shape}")
        if min(values.shape[:3]) < 1:
            raise ValueError(f"grid {self.name!r}: values must have at least one voxel per axis, got {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"grid {self.name!r}: values must be finite")
        if self.grid_class not in GRID_CLASSES:
            raise ValueError(f"grid {self.name!r}: grid_class must be one of {GRID_CLASSES}, got {self.grid_class!r}")
        if self.vector_type is not None and (components != 3 or self.vector_type not in VECTOR_TYPES):
            raise ValueError(f"grid {self.name!r}: vector_type must be None or one of {VECTOR_TYPES} "
                             f"(Vec3s grids only), got {self.vector_type!r}")
        self.values = np.ascontiguousarray(values, dtype=np.float32)
        self.components = components

    @property
    def value_type(self) -> str:
        return VALUE_TYPES[self.components][0]

    @property
    def tree_type(self) -> str:
        return f"Tree_{self.value_type}_5_4_3"


# -- primitives ------------------------------------------------------------------------------------


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    return struct.pack("<I", len(data)) + data


def _metadata_value(value) -> tuple[str, bytes]:
    """(OpenVDB type name, bytes) of one metadata value."""
    if isinstance(value, str):
        return "string", value.encode("utf-8")
    if isinstance(value, (bool, np.bool_)):
        return "bool", struct.pack("<?", bool(value))
    if isinstance(value, (int, np.integer)):
        return "int64", struct.pack("<q", int(value))
    if isinstance(value, (float, np.floating)):
        return "double", struct.pack("<d", float(value))
    if isinstance(value, (tuple, list)) and len(value) == 3 and all(isinstance(v, (int, np.integer)) for v in value):
        return "vec3i", struct.pack("<3i", *(int(v) for v in value))
    raise TypeError(f"metadata value must be a str, bool, int, float or 3 ints, got {value!r}")


def metadata_map(items: dict) -> bytes:
    """A metadata map: uint32 count, then per item name, type name, uint32 size and value."""
    out = [struct.pack("<I", len(items))]
    for name in sorted(items):
        type_name, data = _metadata_value(items[name])
        out += [_string(name), _string(type_name), struct.pack("<I", len(data)), data]
    return b"".join(out)


def transform(voxel_size: float, translation) -> bytes:
    """A ``UniformScaleTranslateMap``: translation, scale, voxel size, inverse scale, inverse
    squared scale and half inverse scale (six Vec3d)."""
    s = float(voxel_size)
    vectors = [tuple(float(t) for t in translation), (s,) * 3, (s,) * 3, (1.0 / s,) * 3, (1.0 / s**2,) * 3,
               (0.5 / s,) * 3]
    return _string("UniformScaleTranslateMap") + b"".join(struct.pack("<3d", *v) for v in vectors)


def _mask(bits: np.ndarray) -> bytes:
    """A node mask: bit ``n`` is bit ``n % 64`` of little-endian 64-bit word ``n // 64``."""
    return np.packbits(np.asarray(bits, dtype=bool).ravel(), bitorder="little").tobytes()


def _values_block(values: np.ndarray, zip_codec: bool) -> bytes:
    """One value block: the flag byte (inactive values are the background), then the active
    values, zlib-compressed where that makes them smaller."""
    raw = np.ascontiguousarray(values, dtype="<f4").tobytes()
    out = struct.pack("<b", NO_MASK_OR_INACTIVE_VALS)
    if not zip_codec:
        return out + raw
    packed = zlib.compress(raw)
    if len(packed) < len(raw):
        return out + struct.pack("<q", len(packed)) + packed
    return out + struct.pack("<q", -len(raw)) + raw


# -- the tree --------------------------------------------------------------------------------------


def _offset(local: np.ndarray, log2_dim: int) -> np.ndarray:
    """Child slot of local child coordinates ``(..., 3)``: x major, z minor."""
    local = np.asarray(local, dtype=np.int64)
    return (local[..., 0] << (2 * log2_dim)) + (local[..., 1] << log2_dim) + local[..., 2]


def leaves(values: np.ndarray):
    """The leaves of a dense grid that hold an active voxel.

    Returns ``(origins, masks, blocks)``: leaf origins ``(n, 3)`` int64 in index space, value
    masks ``(n, 512)`` bool and values ``(n, 512, components)`` float32, voxels in leaf order
    (``x * 64 + y * 8 + z``), leaves sorted by origin.
    """
    scalar = values.ndim == 3
    data = values[..., None] if scalar else values
    shape = np.array(data.shape[:3])
    blocks_per_axis = -(-shape // LEAF_DIM)
    pad = [(0, int(b * LEAF_DIM - n)) for b, n in zip(blocks_per_axis, shape)] + [(0, 0)]
    padded = np.pad(data, pad)
    bx, by, bz = (int(b) for b in blocks_per_axis)
    c = data.shape[-1]
    tiled = padded.reshape(bx, LEAF_DIM, by, LEAF_DIM, bz, LEAF_DIM, c).transpose(0, 2, 4, 1, 3, 5, 6)
    tiled = tiled.reshape(bx * by * bz, LEAF_VOXELS, c)
    active = np.any(tiled != 0, axis=-1)
    keep = np.flatnonzero(active.any(axis=1))
    index = np.stack(np.unravel_index(keep, (bx, by, bz)), axis=1) * LEAF_DIM
    return index.astype(np.int64), active[keep], tiled[keep]


def active_bbox(values: np.ndarray) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """Index bounds (inclusive) of the voxels that are not 0 in every component."""
    on = values != 0 if values.ndim == 3 else np.any(values != 0, axis=-1)
    lo, hi = [], []
    for axis in range(3):
        where = np.flatnonzero(on.any(axis=tuple(a for a in range(3) if a != axis)))
        lo.append(int(where[0]))
        hi.append(int(where[-1]))
    return tuple(lo), tuple(hi)


def _tree(origins: np.ndarray):
    """Group leaf indices under their internal nodes: ``{upper origin: {lower origin: [leaf
    indices]}}``, every level in ascending order (the order of the file)."""
    tree: dict = {}
    for n, origin in enumerate(origins):
        upper = tuple(int(v) for v in origin & ~(SPANS[2] - 1))
        lower = tuple(int(v) for v in origin & ~(SPANS[1] - 1))
        tree.setdefault(upper, {}).setdefault(lower, []).append(n)
    return {u: {l: sorted(ids, key=lambda k: tuple(origins[k])) for l, ids in sorted(lows.items())}
            for u, lows in sorted(tree.items())}


def _internal_topology(origin, child_origins, log2_dim: int, child_span: int, zip_codec: bool,
                       components: int) -> bytes:
    """An internal node without tiles: child mask, value mask (empty), tile values (none
    active), in the order the children follow."""
    local = (np.asarray(child_origins, dtype=np.int64) - np.asarray(origin, dtype=np.int64)) // child_span
    child_mask = np.zeros(1 << (3 * log2_dim), dtype=bool)
    child_mask[_offset(local, log2_dim)] = True
    no_values = np.zeros((0, components), np.float32)
    return _mask(child_mask) + _mask(np.zeros_like(child_mask)) + _values_block(no_values, zip_codec)


def grid_payload(grid: Grid, voxel_size: float, translation, codec: str) -> tuple[bytes, bytes, bytes]:
    """The three parts of a grid after its descriptor: (compression flags + metadata +
    transform, topology, leaf buffers)."""
    flags = CODECS[codec]
    zip_codec = bool(flags & COMPRESS_ZIP)
    origins, masks, blocks = leaves(grid.values)
    c = grid.components

    meta = {"name": grid.name, "class": grid.grid_class, "is_saved_as_half_float": False,
            "file_compression": codec, "file_voxel_count": int(masks.sum())}
    if len(origins):
        meta["file_bbox_min"], meta["file_bbox_max"] = active_bbox(grid.values)
    if grid.vector_type is not None:
        meta["vector_type"] = grid.vector_type
    meta.update(grid.metadata)
    head = struct.pack("<I", flags) + metadata_map(meta) + transform(voxel_size, translation)

    tree = _tree(origins)
    topology = [struct.pack("<i", 1), np.zeros(c, "<f4").tobytes(), struct.pack("<II", 0, len(tree))]
    buffers = []
    for upper, lowers in tree.items():
        topology += [struct.pack("<3i", *upper),
                     _internal_topology(upper, list(lowers), LOG2_DIMS[2], SPANS[1], zip_codec, c)]
        for lower, ids in lowers.items():
            topology.append(_internal_topology(lower, origins[ids], LOG2_DIMS[1], SPANS[0], zip_codec, c))
            for k in ids:
                mask = _mask(masks[k])
                topology.append(mask)
                buffers += [mask, _values_block(blocks[k][masks[k]], zip_codec)]
    return head, b"".join(topology), b"".join(buffers)


def write_vdb_grids(handle, grids, voxel_size: float = 1.0, translation=(0.0, 0.0, 0.0), codec: str = "zip",
                    file_metadata: dict | None = None) -> None:
    """Write ``grids`` (a sequence of :class:`Grid`) as one ``.vdb`` file to the binary file
    ``handle``, all with the same transform.

    Parameters
    ----------
    handle : binary file
        A new file, written from its start (the grid offsets count from there).
    grids : sequence of Grid
        Names must be unique.
    voxel_size : float
        World size of a voxel (> 0).
    translation : sequence of 3 float
        World position of the centre of voxel ``(0, 0, 0)``.
    codec : {"zip", "none"}
    file_metadata : dict, optional
        The file's own metadata (e.g. ``{"creator": "..."}``).
    """
    if codec not in CODECS:
        raise ValueError(f"codec must be one of {tuple(CODECS)}, got {codec!r}")
    names = [g.name for g in grids]
    if len(set(names)) != len(names):
        raise ValueError(f"grid names must be unique, got {names}")
    if handle.tell() != 0:
        raise ValueError(f"handle must be at the start of a file, got position {handle.tell()}")
    header = io.BytesIO()
    header.write(struct.pack("<qIIIB", MAGIC, FILE_VERSION, *LIBRARY_VERSION, 1))
    header.write(str(uuid.uuid4()).upper().encode("ascii"))
    header.write(metadata_map(dict(file_metadata or {})))
    header.write(struct.pack("<I", len(grids)))
    handle.write(header.getvalue())
    for grid in grids:
        head, topology, buffers = grid_payload(grid, voxel_size, translation, codec)
        descriptor = _string(grid.name) + _string(grid.tree_type) + _string("")
        grid_pos = handle.tell() + len(descriptor) + 24
        block_pos = grid_pos + len(head) + len(topology)
        end_pos = block_pos + len(buffers)
        handle.write(descriptor + struct.pack("<3q", grid_pos, block_pos, end_pos))
        handle.write(head)
        handle.write(topology)
        handle.write(buffers)
