"""A scene uploaded to a Warp device: the arrays every kernel reads.

2D grids are lifted to one-cell-thick 3D slabs (``warp_mas.rays``) so that every kernel has one
code path. The grids are built on first use; the only kernel launched here marks the bricks of
cells that absorb anything (for the exact march).
"""

from __future__ import annotations

import copy
import functools

import numpy as np
import warp as wp

from . import host_buffers
from .bricks import absorbs, brick_occupancy, forward_reach
from .kernels.exact import BRICK_SIZE, brick_count, mark_bricks
from .kernels.shading import FALLOFF_CODES
from .quiet import init_warp
from .rays import boundary_cells, light_cells, volume_positions, volume_shape
from .scene import Scene
from .threads import bounds, by_rows, resolve_threads, run_pieces


#: Extinction standing for ``a = 1``: ``exp(-1e30 * l)`` is 0 for any length above 1e-28, and a
#: zero-length crossing adds 0 instead of ``inf * 0 = NaN``.
OPAQUE_EXTINCTION = 1.0e30


def extinction_of(absorption: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``sigma = -ln(1 - a)`` per cell length, float32 (into ``out`` or a new array);
    ``OPAQUE_EXTINCTION`` for opaque cells. The logarithm (in float64) is taken only where
    ``a > 0``: empty cells are 0 either way."""
    absorption = np.asarray(absorption)
    sigma = np.zeros(absorption.shape, np.float32) if out is None else out
    if out is not None:
        sigma.fill(0)
    where = absorption > 0
    with np.errstate(divide="ignore"):
        values = -np.log1p(-absorption[where].astype(np.float64))
    sigma[where] = np.minimum(values, OPAQUE_EXTINCTION).astype(np.float32)
    return sigma


def absorbing_box(absorption: np.ndarray, threads: int = 1) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """Lower and upper (exclusive) cell corner of the cells that absorb anything, as 3D
    ``(z, y, x)``; an empty box ``(0,0,0), (0,0,0)`` for an empty grid. Slabs of the first axis
    are scanned on ``threads`` threads (NumPy releases the GIL); the box is the same."""
    grid = absorption if absorption.ndim == 4 else absorption[None]
    n0 = grid.shape[0]
    slabs = bounds(n0, min(n0, 4 * max(1, int(threads))))
    seen = [None] * len(slabs)

    def scan(_worker, k):
        occupied = absorbs(grid[slabs[k][0]:slabs[k][1]])
        seen[k] = (occupied.any(axis=(1, 2)), occupied.any(axis=(0, 2)), occupied.any(axis=(0, 1)))

    run_pieces(len(slabs), scan, threads)
    along = [np.concatenate([s[0] for s in seen]), np.logical_or.reduce([s[1] for s in seen]),
             np.logical_or.reduce([s[2] for s in seen])]
    if not along[0].any():
        return (0, 0, 0), (0, 0, 0)
    where = [np.flatnonzero(a) for a in along]
    return tuple(int(w[0]) for w in where), tuple(int(w[-1]) + 1 for w in where)


def upload_vec3(values: np.ndarray, device) -> wp.array:
    """A ``(n, 3)`` float32 array that nothing else holds, as a ``wp.vec3`` device array; on the
    CPU it is wrapped, not copied."""
    return wp.array(values, dtype=wp.vec3, device=device, copy=not device.is_cpu)


def make_bricks(extinction: wp.array, shape3, device, threads: int = 1) -> wp.array:
    """The march's brick field of an extinction field (flat ``(n_cells,)`` vec3) on ``device``:
    per octant of travel and brick, the side of the empty cube of bricks ahead
    (``warp_mas.bricks.forward_reach``). The occupancy comes from NumPy on the CPU (by rows of
    bricks on ``threads`` threads), from ``kernels.exact.mark_bricks`` on a GPU."""
    if wp.get_device(device).is_cpu:
        return upload_bricks(brick_occupancy(extinction.numpy(), shape3, threads), shape3, device)
    occupied = wp.zeros(brick_count(shape3), dtype=wp.uint8, device=device)
    wp.launch(mark_bricks, dim=tuple(shape3), inputs=[extinction, wp.vec3i(*shape3)], outputs=[occupied],
              device=device, record_tape=False)
    return upload_bricks(occupied.numpy() != 0, shape3, device)


def upload_bricks(occupied: np.ndarray, shape3, device) -> wp.array:
    """The march's brick field (``forward_reach``, ``(8 * n_bricks,)`` uint8: octant-major) of a
    flat brick occupancy, on ``device``."""
    grid = tuple(-(-int(n) // BRICK_SIZE) for n in shape3)
    reach = forward_reach(np.asarray(occupied, bool).reshape(grid)).reshape(-1)
    return wp.array(reach, dtype=wp.uint8, device=device)


@functools.lru_cache(maxsize=8)
def _cpu_rays(grid: tuple) -> tuple[wp.array, wp.array]:
    """``(ray_ends, all_rays)`` of a grid on the CPU, shared by every scene of that shape: only
    kernels read them (``boundary_cells`` is read-only), and building them was a tenth of the
    fixed cost of a ``propagate``."""
    ends = boundary_cells(grid)
    ids = np.arange(len(ends), dtype=np.int32)
    ids.flags.writeable = False
    return (wp.array(ends, dtype=wp.vec3i, device="cpu", copy=False),
            wp.array(ids, dtype=wp.int32, device="cpu", copy=False))


class DeviceScene:
    """Device arrays of a scene: absorption-derived grids, light data and ray targets."""

    def __init__(self, scene: Scene, device=None, *, threads: int | None = None):
        init_warp(device)  # without Warp's CUDA driver notice on a CPU-only machine
        self.device = wp.get_device(device)
        #: CPU threads the kernels of this scene are split over (``warp_mas.threads``).
        self.threads = resolve_threads(threads)
        self.grid = scene.shape
        self.ndim = scene.ndim
        self.shape3 = volume_shape(self.grid)
        self.shape_vec = wp.vec3i(*self.shape3)
        self.n_cells = int(np.prod(self.grid))
        self.lights = list(scene.lights)
        self.n_lights = len(self.lights)
        positions = np.array([l.position for l in self.lights], dtype=np.float64)
        self.light_positions_np = volume_positions(positions, self.ndim)
        self.light_cells_np = light_cells(positions, self.grid)
        radiance = np.array([np.multiply(l.color, l.intensity) for l in self.lights], dtype=np.float32)
        self.radiance_np = radiance
        falloff = np.array([FALLOFF_CODES[l.falloff] for l in self.lights], dtype=np.int32)
        # on the CPU these wrap the NumPy arrays made here (nothing else holds them): no copies
        copy = not self.device.is_cpu
        self.light_positions = wp.array(self.light_positions_np, dtype=wp.vec3, device=self.device, copy=copy)
        self.light_positions64 = wp.array(volume_positions(positions, self.ndim, np.float64), dtype=wp.vec3d,
                                          device=self.device, copy=copy)
        self.light_cells = wp.array(self.light_cells_np, dtype=wp.vec3i, device=self.device, copy=copy)
        self.light_radiance = wp.array(radiance, dtype=wp.vec3, device=self.device, copy=copy)
        self.light_falloff = wp.array(falloff, dtype=wp.int32, device=self.device, copy=copy)
        self._ray_ends = None
        self._ray_steps = None
        self._all_rays = None
        self._all_cells = None
        self.set_absorption(scene.absorption)

    def light_subset(self, lo: int, hi: int) -> "DeviceScene":
        """The same grids with only lights ``lo:hi`` (views of the light arrays, no copies).

        Build the grids a method needs (``absorption`` or ``extinction``) before taking
        subsets, so that they are shared rather than built once per subset.
        """
        sub = copy.copy(self)
        sub.lights = self.lights[lo:hi]
        sub.n_lights = hi - lo
        for name in ("light_positions_np", "light_cells_np", "radiance_np", "light_positions", "light_positions64",
                     "light_cells", "light_radiance", "light_falloff"):
            setattr(sub, name, getattr(self, name)[lo:hi])
        sub._ray_steps = None if self._ray_steps is None else self._ray_steps[lo:hi]
        return sub

    def set_absorption(self, absorption: np.ndarray):
        """Take a new absorption grid. The device grids derived from it are built on first use,
        as new arrays: a tape that recorded the old ones keeps them intact."""
        self.absorption_np = np.ascontiguousarray(absorption, dtype=np.float32)
        self._absorption = None
        self._extinction = None
        self._box = None
        self._bricks = None

    def _field(self, of) -> wp.array:
        """``of(absorption rows, out rows)`` of the whole grid on the device. On the CPU it is
        written by slices of rows on the scene's threads, into a host array an earlier call
        left free (``host_buffers``: no page faults)."""
        flat = self.absorption_np.reshape(self.n_cells, 3)
        if not self.device.is_cpu:
            return upload_vec3(of(flat), self.device)
        out = host_buffers.take(flat.shape, np.float32, zero=False)
        by_rows(lambda lo, hi: of(flat[lo:hi], out[lo:hi]), self.n_cells, self.threads)
        return upload_vec3(out, self.device)

    @property
    def absorption(self) -> wp.array:
        """The absorption per cell, ``(n_cells,)`` vec3: what the Bresenham deposit reads (it
        forms each step's ``1 - a`` itself). On the CPU it wraps ``absorption_np``, no copy."""
        if self._absorption is None:
            flat = self.absorption_np.reshape(self.n_cells, 3)
            self._absorption = wp.array(flat, dtype=wp.vec3, device=self.device, copy=not self.device.is_cpu)
        return self._absorption

    @property
    def extinction(self) -> wp.array:
        """``-ln(1 - a)`` per cell length, ``(n_cells,)`` vec3: what the exact march integrates."""
        if self._extinction is None:
            self._extinction = self._field(extinction_of)
        return self._extinction

    @property
    def bricks(self) -> wp.array:
        """Per octant of travel and brick of 16**3 cells, the side of the empty cube of bricks
        ahead (0 for a brick that absorbs; ``warp_mas.bricks``): what lets the exact march jump
        across empty space."""
        if self._bricks is None:
            self._bricks = make_bricks(self.extinction, self.shape3, self.device, self.threads)
        return self._bricks

    @property
    def box_lo(self) -> wp.vec3i:
        """Lower cell corner of the absorbing cells' bounding box (3D, ``(z, y, x)``)."""
        if self._box is None:
            self._box = absorbing_box(self.absorption_np, self.threads)
        return wp.vec3i(*self._box[0])

    @property
    def box_hi(self) -> wp.vec3i:
        """Upper (exclusive) cell corner of the absorbing cells' bounding box."""
        if self._box is None:
            self._box = absorbing_box(self.absorption_np, self.threads)
        return wp.vec3i(*self._box[1])

    @property
    def ray_ends_np(self) -> np.ndarray:
        return boundary_cells(self.grid)

    @property
    def ray_ends(self) -> wp.array:
        """Target cell of every Bresenham ray: the boundary cells, ``(n_rays,)`` vec3i."""
        if self._ray_ends is None:
            if self.device.is_cpu:
                self._ray_ends = _cpu_rays(self.grid)[0]
            else:
                self._ray_ends = wp.array(self.ray_ends_np, dtype=wp.vec3i, device=self.device)
        return self._ray_ends

    @property
    def ray_steps(self) -> wp.array:
        """Cells each light's ray wrote at its last cast, ``(n_lights, n_rays)`` int32 (written
        by ``bresenham_deposit``): the work count without a pass over the blackboard."""
        if self._ray_steps is None:
            self._ray_steps = wp.zeros((self.n_lights, self.n_rays), dtype=wp.int32, device=self.device)
        return self._ray_steps

    @property
    def n_rays(self) -> int:
        return self.ray_ends.shape[0]

    @property
    def all_rays(self) -> wp.array:
        """The ids of every ray, ``0 .. n_rays - 1``."""
        if self._all_rays is None:
            if self.device.is_cpu:
                self._all_rays = _cpu_rays(self.grid)[1]
            else:
                self._all_rays = wp.array(np.arange(self.n_rays, dtype=np.int32), dtype=wp.int32, device=self.device)
        return self._all_rays

    @property
    def all_cells(self) -> wp.array:
        if self._all_cells is None:
            self._all_cells = wp.array(np.arange(self.n_cells, dtype=np.int32), dtype=wp.int32, device=self.device)
        return self._all_cells

    @property
    def jitter(self) -> wp.vec3:
        """Axes along which sub-cell samples move: not z for a 2D grid."""
        return wp.vec3(0.0 if self.ndim == 2 else 1.0, 1.0, 1.0)
