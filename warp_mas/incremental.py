"""Incremental propagation for animation: reuse the blackboard when objects move and lights stay.

The paper (end of section 3.4) notes that when the lights stay where they are and objects move a
little from frame to frame, the previous blackboard can be reused, since the propagation can be
continued from any position; it adds that the bookkeeping grows frame after frame and recommends
a full computation from scratch once the memory passes a maximum. :class:`Propagator` does that
on a Warp device.

How a frame is updated
----------------------
1. **What changed.** The cells whose absorption differs between the previous and the new grid,
   compared exactly (``!=`` on the float32 values). After :meth:`Propagator.move_object` only the
   cells under the object's old and new bounds (plus one cell) are re-rasterised and compared.
   The changed cells are grouped into at most :data:`MAX_BOXES` axis-aligned boxes (their
   bounding box, split at empty gaps of at least :data:`MIN_GAP` cells), each dilated by one cell.
2. **Bresenham: which rays.** A ray is recast when it visits a changed cell. Kernel
   ``warp_mas.kernels.affected.select_rays`` clips the ray's line (light cell centre -> end cell
   centre) to each dilated box (Bresenham cells stay within half a cell of that line) and looks,
   at the steps inside it only, at the ray's cells (a closed form of the Bresenham recurrence)
   against a mask of the changed cells. Selections are per light.
3. **Bresenham: recasting.** Kernel ``bresenham_update`` walks each selected ray once carrying
   both the old and the new transmittance, and adds to every cell the difference of the two
   deposits (fixed-point integers: the removal is exact, there is no drift). Cells before the
   first changed one get no write at all: the paper's "continue the propagation from any
   position". ``fused=False`` instead calls ``cast_bresenham(..., sign=-1)`` with the old and
   ``sign=+1`` with the new absorption, with the same result bit for bit.
4. **Exact.** A cell is recomputed (``cast_exact`` overwrites it) when the segment from the light
   to its centre meets a dilated box, which covers the segments to all its sub-cell samples
   (kernel ``select_cells``, run only over the box's "shadow": the window of cells behind the
   box as seen from the light, :func:`shadow_window`). The absorbing box that the exact march is
   clipped to is kept exact from per-slice counts of absorbing cells.
5. **Shading.** Only the cells of that shadow window (union over the lights) are shaded again
   (the full shading pass's kernel on the window's box: ``launch_shade(window=)``), into the
   propagator's own output buffers; each :class:`~warp_mas.result.Result` gets copies it owns.

The old and the new field (the absorption for Bresenham, its extinction for exact mode) are
separate device arrays (double buffering): the new one is a copy of the old with the changed
cells rewritten, and no array is written once a pass has read it, so a ``wp.Tape`` that recorded
one still sees its values. Arrays passed to :meth:`Propagator.update` are copied, never
written.

When an update would cost about as much as a full propagation (Bresenham: more than
:data:`MAX_RAY_FRACTION` of all light-ray pairs selected; exact: every cell) the frame is
computed in full instead (``stats["reason"] == "large"``).

``stats["work"]`` counts, for Bresenham, the steps of the recast rays under the old absorption
(the removal) plus those under the new one (the re-adding), i.e. what the two ``cast_bresenham``
passes do, whichever way they run; ``stats["steps"]`` is the cells the fused walk visited. For
exact mode it is ``exact_work`` of the recomputed cells. A full run's work is that of
:func:`warp_mas.propagate`.

Memory and the cap
------------------
:attr:`Propagator.memory_bytes` counts everything the propagator holds between frames
(:meth:`Propagator.memory_breakdown` by part):

* the blackboard (``n_lights * n_cells * 28`` bytes);
* the current device field (12 bytes a cell; the previous one is held only during a frame) and
  the host copy of the grid (12 bytes a cell);
* the output buffers (``(n_lights + 1) * n_cells * 12`` bytes), updated in place frame to frame;
* the device ray targets, per-ray step counts and id lists of the full pass, the changed-cell mask (1 byte a cell,
  Bresenham) or the per-slice counts (exact);
* the **change log**: one :class:`ChangeRecord` per incremental frame since the last full
  computation -- the changed cells (id, old and new absorption: 28 bytes a cell), the object
  offsets before and after, and the per-light ray (or cell) selections that were recomputed
  (4 bytes an id). :meth:`Propagator.undo` uses it to step a frame back incrementally.

When ``memory_bytes`` plus the new frame's record would pass ``memory_cap_bytes``, that frame is
a full recompute from scratch (``stats["full"]`` True, ``stats["reason"] == "cap"``) and the log
is released. The default cap (``None``) is twice the memory held right after the first run, so
the log may grow to about the size of the propagator's state. A cap below the state itself makes
every frame a full one; ``math.inf`` never caps.

Results equal a full :func:`warp_mas.propagate` of the current grid: bit for bit in the
blackboard for Bresenham (integer sums), frame after frame; exact mode recomputes the affected
cells with the same kernel, and the cells it keeps were computed with an earlier absorbing box
(the march is clipped to it), which can move their values by float rounding (about 1e-6).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from numbers import Integral, Real
from types import SimpleNamespace

import numpy as np
import warp as wp

from .blackboard import Blackboard
from .device_scene import DeviceScene, extinction_of, upload_bricks
from .kernels import affected as ka
from .kernel_cache import load_kernels, modules_for
from .kernels.exact import BRICK_SIZE, brick_count
from .propagate import (cast_bresenham, cast_exact, check_memory, exact_work, launch_shade, make_result,
                        resolve_settings, scene_constants, shade)
from .result import Result
from .scene import Scene, validate_absorption
from .threads import check_threads, parallel_launch, threads_for

__all__ = ["Propagator", "ChangeRecord", "changed_boxes", "shadow_window", "MAX_BOXES"]

#: Changed cells are grouped into at most this many boxes.
MAX_BOXES = 8

#: Two groups of changed cells are boxed separately when at least this many empty cell slices
#: separate them (each box is dilated by one cell, so narrower gaps save nothing).
MIN_GAP = 3

#: CPU threads share a fused Bresenham update only when its rays walk at least this many cells
#: per cell of the grid: each extra thread's copy of the light's records costs a pass over them.
SPLIT_WORK_PER_CELL = 4

#: Bresenham frames that select more than this fraction of all (light, ray) pairs are computed in
#: full: removing and re-adding a ray costs twice its cast.
MAX_RAY_FRACTION = 0.5


# --------------------------------------------------------------------------- geometry on the host


def changed_boxes(coords: np.ndarray, max_boxes: int = MAX_BOXES, min_gap: int = MIN_GAP) -> list[tuple]:
    """Group cells into a few axis-aligned boxes.

    Parameters
    ----------
    coords : ndarray of int, shape ``(n, 3)``
        Cell indices ``(z, y, x)``.
    max_boxes : int
        At most this many boxes.
    min_gap : int
        A box is split where at least this many consecutive slices along one axis hold no cell.

    Returns
    -------
    list of (lo, hi)
        Integer corners, ``hi`` exclusive, as tuples of 3 ints; empty for no cells. Every cell
        lies in one box.
    """
    coords = np.asarray(coords, dtype=np.int64).reshape(-1, 3)
    if len(coords) == 0:
        return []
    groups = [coords]
    while len(groups) < max_boxes:
        best = None  # (volume, group index, axis, split value)
        for g, pts in enumerate(groups):
            lo, hi = pts.min(axis=0), pts.max(axis=0) + 1
            volume = int(np.prod(hi - lo))
            for axis in range(3):
                occupied = np.zeros(int(hi[axis] - lo[axis]), dtype=bool)
                occupied[pts[:, axis] - lo[axis]] = True
                empty = np.flatnonzero(~occupied)
                if len(empty) < min_gap:
                    continue
                # longest run of empty slices
                breaks = np.flatnonzero(np.diff(empty) != 1)
                starts = np.concatenate([[0], breaks + 1])
                ends = np.concatenate([breaks, [len(empty) - 1]])
                lengths = ends - starts + 1
                k = int(np.argmax(lengths))
                if lengths[k] >= min_gap and (best is None or volume > best[0]):
                    best = (volume, g, axis, int(lo[axis] + empty[starts[k]]))
        if best is None:
            break
        _, g, axis, split = best
        pts = groups.pop(g)
        below = pts[:, axis] < split
        groups.extend([pts[below], pts[~below]])
    return [(tuple(int(v) for v in pts.min(axis=0)), tuple(int(v) + 1 for v in pts.max(axis=0))) for pts in groups]


def dilate(boxes: list[tuple], cells: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Float corners of the boxes grown by ``cells`` on every side, as ``(n, 3)`` arrays."""
    lo = np.array([b[0] for b in boxes], dtype=np.float64).reshape(-1, 3) - cells
    hi = np.array([b[1] for b in boxes], dtype=np.float64).reshape(-1, 3) + cells
    return lo, hi


def shadow_window(origin, box_lo: np.ndarray, box_hi: np.ndarray, shape3) -> tuple[tuple, tuple] | None:
    """Cell window holding every cell whose centre ``c`` has a segment ``origin -> c`` that
    meets one of the closed boxes ``[box_lo[b], box_hi[b]]``.

    Such a ``c`` is ``origin + s (q - origin)`` for a point ``q`` of a box and ``s >= 1``: the
    box scaled about the origin, whose corners move linearly with ``s``. The scaled box leaves
    the grid beyond some ``s_max`` (one linear bound per axis), so the hull of the box at
    ``s = 1`` and at ``s = s_max`` holds all of them.

    Returns
    -------
    (lo, hi) or None
        Integer cell corners, ``hi`` exclusive, clipped to the grid; None when empty.
    """
    p = np.asarray(origin, dtype=np.float64)
    n = np.asarray(shape3, dtype=np.float64)
    lo_all, hi_all = [], []
    for blo, bhi in zip(np.asarray(box_lo, np.float64), np.asarray(box_hi, np.float64)):
        if np.all(p >= blo) and np.all(p <= bhi):
            return (0, 0, 0), tuple(int(v) for v in shape3)
        s_max = math.inf
        for i in range(3):
            a, b = blo[i] - p[i], bhi[i] - p[i]
            if a > 0:
                s_max = min(s_max, (n[i] - p[i]) / a)
            elif b < 0:
                s_max = min(s_max, -p[i] / b)
        s_max = max(s_max, 1.0)
        far_lo, far_hi = p + s_max * (blo - p), p + s_max * (bhi - p)
        lo_all.append(np.minimum(blo, far_lo))
        hi_all.append(np.maximum(bhi, far_hi))
    if not lo_all:
        return None
    lo = np.clip(np.floor(np.min(lo_all, axis=0)) - 1, 0, n).astype(np.int64)
    hi = np.clip(np.ceil(np.max(hi_all, axis=0)) + 1, 0, n).astype(np.int64)
    if np.any(hi <= lo):
        return None
    return tuple(int(v) for v in lo), tuple(int(v) for v in hi)


def _union_window(windows):
    windows = [w for w in windows if w is not None]
    if not windows:
        return None
    lo = tuple(min(w[0][i] for w in windows) for i in range(3))
    hi = tuple(max(w[1][i] for w in windows) for i in range(3))
    return lo, hi


def _volume(window) -> int:
    return 0 if window is None else int(np.prod(np.subtract(window[1], window[0])))


# --------------------------------------------------------------------------- bookkeeping


@dataclass
class ChangeRecord:
    """One incremental frame in the change log (see the module notes on memory).

    Attributes
    ----------
    frame : int
        Index of the ``run()`` that applied it (0 is the first run).
    cells : ndarray of int32
        Flat (C-order) indices of the cells that changed.
    before, after : ndarray of float32, shape ``(n, 3)``
        Their absorption before and after.
    offsets_before, offsets_after : ndarray or None
        Every object's offset before and after (None for a scene without objects).
    boxes : list of (lo, hi)
        The boxes the changed cells were grouped into (3D cell corners, ``hi`` exclusive).
    selection : list of wp.array
        Per light, the rays (Bresenham) or cells (exact) that were recomputed.
    window : (lo, hi) or None
        The cells that were shaded again.
    work : int
        The work of the frame.
    """

    frame: int
    cells: np.ndarray
    before: np.ndarray
    after: np.ndarray
    offsets_before: np.ndarray | None
    offsets_after: np.ndarray | None
    boxes: list
    selection: list = field(default_factory=list)
    window: tuple | None = None
    work: int = 0

    @property
    def nbytes(self) -> int:
        """Host and device bytes this record holds."""
        total = self.cells.nbytes + self.before.nbytes + self.after.nbytes + 48 * len(self.boxes)
        for offsets in (self.offsets_before, self.offsets_after):
            total += 0 if offsets is None else offsets.nbytes
        total += sum(4 * int(ids.shape[0]) for ids in self.selection)
        return int(total)


@dataclass
class _Change:
    cells: np.ndarray
    before: np.ndarray
    after: np.ndarray
    offsets_before: np.ndarray | None
    offsets_after: np.ndarray | None
    undo_of: ChangeRecord | None = None


def _check_cap(cap):
    if cap is None:
        return None
    if isinstance(cap, bool) or not isinstance(cap, Real):
        raise TypeError(f"memory_cap_bytes must be a number of bytes or None, got {cap!r}")
    if math.isnan(cap) or cap < 0:
        raise ValueError(f"memory_cap_bytes must be >= 0, got {cap!r}")
    return cap if math.isinf(cap) else int(cap)


# --------------------------------------------------------------------------- the propagator


class Propagator:
    """Propagation state kept on a Warp device between the frames of an animation.

    Parameters
    ----------
    scene : Scene
        The scene of the first frame. Its lights stay fixed; its grid changes through
        :meth:`update` or :meth:`move_object`.
    method, combine, samples : optional
        As for :func:`warp_mas.propagate` (defaults from the scene's ``[render]`` table).
    device : str, optional
        Warp device; default Warp's default device.
    memory_cap_bytes : int, optional
        Cap on :attr:`memory_bytes`: a frame whose bookkeeping would pass it is computed from
        scratch and the change log is released. Default: twice the memory held after the first
        run. ``0`` makes every frame a full one; ``math.inf`` never caps.
    fused : bool, optional
        Bresenham: replace each affected ray's contribution in one walk (kernel
        ``bresenham_update``, the default) rather than with two ``cast_bresenham`` passes
        (``sign=-1`` with the old, ``+1`` with the new absorption). The results are identical.
    threads : int, optional
        CPU threads the kernels are split over (``warp_mas.threads``), at most (small launches
        use fewer); default ``WARP_MAS_THREADS``, else every CPU this process may use. Every
        frame is bit-identical for every thread count.

    Examples
    --------
    ::

        prop = Propagator(scene, "bresenham", device="cpu")
        first = prop.run()                   # a full propagation
        prop.move_object(1, (0.0, 2.0))      # object 1, 2 cells along x from where the scene has it
        frame = prop.run()                   # only the rays that visit a changed cell are recast
        frame.stats["work"], frame.stats["full"]
    """

    def __init__(self, scene: Scene, method: str | None = None, combine: str | None = None, *,
                 samples: int | None = None, device=None, memory_cap_bytes=None, fused: bool = True,
                 threads: int | None = None):
        method, combine, samples = resolve_settings(scene, method, combine, samples)
        check_threads(threads)
        if not isinstance(fused, bool):
            raise TypeError(f"fused must be a bool, got {fused!r}")
        self.fused = fused
        self.method, self.combine, self.samples = method, combine, samples
        self._cap_arg = _check_cap(memory_cap_bytes)
        check_memory(scene, True, device, caller="Propagator")  # every light's blackboard and shading stay on the device
        self._scene = scene
        self._dscene = DeviceScene(scene, device, threads=threads)
        ds = self._dscene
        self.device = ds.device
        load_kernels(modules_for(method, "incremental"), self.device)  # compiling stays out of frame times
        self._grid = ds.grid
        self._shape3 = ds.shape3
        self._absorption = np.array(scene.absorption, dtype=np.float32, order="C", copy=True)
        # The device field the method reads (absorption or extinction) and, for exact mode,
        # the absorbing box: kept here, not in the DeviceScene (whose lazy fields stay unbuilt),
        # and replaced by new arrays at every change.
        self._field = None
        self._box = ((0, 0, 0), (0, 0, 0))
        self._mask = None  # Bresenham: per-cell flags of the changed cells (zeros between frames)
        self._slice_counts = None  # exact: absorbing cells per z, y and x slice (keeps the box tight)
        self._brick_counts = None  # exact: absorbing cells per brick (the march skips empty ones)
        self._bricks = None
        self._blackboard = Blackboard(ds.n_lights, ds.grid, ds.device, floating=method == "exact")
        cell_centres = ds.light_cells_np.astype(np.float64) + 0.5
        # where the shadow of a change starts: Bresenham rays start at the light cell's centre
        self._origins = cell_centres if method == "bresenham" else ds.light_positions_np.astype(np.float64)
        self._objects = list(scene.objects)
        self._base_objects = list(scene.objects)
        self._offsets = np.zeros((len(self._objects), scene.ndim), dtype=np.float64)
        self._track_objects = bool(self._objects)
        self._background = None
        self._pending_offsets: dict[int, np.ndarray] = {}
        self._pending_grid: np.ndarray | None = None
        self._pending_undo: ChangeRecord | None = None
        self._log: list[ChangeRecord] = []
        self._outputs = None  # (per_light, shading): device buffers updated in place, never handed out
        self._count_total = 0
        self._full_work = None
        self._runs = 0
        self._frames_since_full = 0
        self._cap = self._cap_arg

    # ------------------------------------------------------------------ public state

    @property
    def grid(self) -> tuple[int, ...]:
        return self._grid

    @property
    def n_lights(self) -> int:
        return self._dscene.n_lights

    @property
    def absorption(self) -> np.ndarray:
        """A copy of the grid of the last :meth:`run` (pending changes not applied)."""
        return self._absorption.copy()

    @property
    def offsets(self) -> np.ndarray:
        """Each object's offset from its position in the constructing scene, as of the last run."""
        return self._offsets.copy()

    @property
    def objects(self) -> list:
        """The objects as of the last run (moved copies), or [] once :meth:`update` detached them."""
        return list(self._objects) if self._track_objects else []

    @property
    def scene(self) -> Scene:
        """The scene as of the last :meth:`run`: the current grid, objects and the same lights."""
        return self._scene.replace(absorption=self._absorption, objects=self.objects)

    @property
    def history(self) -> list[ChangeRecord]:
        """The change log: one record per incremental frame since the last full computation."""
        return list(self._log)

    @property
    def memory_cap_bytes(self):
        """The cap in force (bytes), or None before the first run when the default applies."""
        return self._cap

    @property
    def memory_bytes(self) -> int:
        """Bytes held between frames (see the module notes); the sum of :meth:`memory_breakdown`."""
        return sum(self.memory_breakdown().values())

    def memory_breakdown(self) -> dict:
        """What :attr:`memory_bytes` counts, in bytes, by part."""
        ds, n = self._dscene, self._dscene.n_cells
        static = sum(int(a.capacity) for a in (ds._ray_ends, ds._all_rays, ds._all_cells, ds._ray_steps)
                     if a is not None)
        static += ds.n_lights * (12 + 12 + 12 + 4)
        outputs = 0 if self._outputs is None else sum(int(a.capacity) for a in self._outputs)
        return {
            "blackboard": int(self._blackboard.nbytes),
            "field": 12 * n,
            "host_absorption": int(self._absorption.nbytes),
            "outputs": outputs,
            "rays_and_ids": static + (0 if self._mask is None else int(self._mask.capacity))
                            + (0 if self._slice_counts is None else
                                      sum(int(c.nbytes) for c in self._slice_counts)
                                      + int(self._brick_counts.nbytes) + int(self._bricks.capacity)),
            "change_log": sum(r.nbytes for r in self._log),
        }

    # ------------------------------------------------------------------ recording changes

    def update(self, absorption) -> None:
        """Record a new absorption grid for the next :meth:`run`.

        The grid replaces the whole scene: pending object moves are dropped and object tracking
        ends (:meth:`move_object` raises afterwards). The array is copied; neither it nor any
        device array already uploaded is ever modified.
        """
        if self._pending_undo is not None:
            raise ValueError("an undo() is pending: run() it before recording new changes")
        grid = validate_absorption(absorption)
        if grid.shape != self._absorption.shape:
            raise ValueError(f"absorption must keep the grid shape {self._absorption.shape}, got {grid.shape}")
        self._pending_grid = grid
        self._pending_offsets.clear()
        self._track_objects = False

    def move_object(self, index: int, offset) -> None:
        """Place ``scene.objects[index]`` at ``offset`` from its position in the constructing scene.

        Offsets are **absolute** (as in ``warp_mas.animation.object_offsets``): moving an
        object to the same offset twice is no change, and ``(0, ...)`` puts it back. Several
        moves before a :meth:`run` are applied together. The object may leave the grid (it is
        clipped, as by ``warp_mas.objects.rasterize``).
        """
        if self._pending_undo is not None:
            raise ValueError("an undo() is pending: run() it before recording new changes")
        if not self._base_objects:
            raise ValueError("move_object needs a scene built from objects (scene.objects is empty); "
                             "use update(absorption=...) for a scene built from an array")
        if not self._track_objects:
            raise ValueError("move_object is unavailable after update(absorption=...) replaced the grid")
        n = len(self._base_objects)
        if isinstance(index, bool) or not isinstance(index, Integral):
            raise TypeError(f"index must be an int, got {index!r}")
        if not 0 <= index < n:
            raise ValueError(f"index must be in [0, {n}) (the scene has {n} objects), got {index!r}")
        ndim = len(self._grid)
        try:
            off = np.asarray(offset, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"offset must be a sequence of {ndim} numbers, got {offset!r}") from None
        if off.shape != (ndim,):
            raise ValueError(f"offset must have {ndim} components, got {offset!r}")
        if not np.all(np.isfinite(off)):
            raise ValueError(f"offset must be finite, got {offset!r}")
        if self._background is None:
            self._check_objects()
        self._pending_offsets[int(index)] = off

    def undo(self) -> None:
        """Step back one frame: the next :meth:`run` restores the grid (and object offsets) from
        before the last incremental frame, reusing that frame's ray or cell selection.

        Only frames since the last full computation are in the log.
        """
        if self._pending_grid is not None or self._pending_offsets or self._pending_undo is not None:
            raise ValueError("changes are pending: run() them before undo()")
        if not self._log:
            raise ValueError("nothing to undo: the change log is empty (it is released by every full computation)")
        self._pending_undo = self._log.pop()

    # ------------------------------------------------------------------ running

    def run(self, *, full: bool = False) -> Result:
        """Propagate the pending changes and return the shading of the current grid.

        Parameters
        ----------
        full : bool, optional
            Recompute everything from scratch (and release the change log).

        Returns
        -------
        Result
            As from :func:`warp_mas.propagate`; ``stats`` holds ``full`` (bool), ``reason``
            (``"first"``, ``"forced"``, ``"cap"``, ``"large"`` or None for an incremental frame),
            ``work`` (Bresenham: ray steps of the recast rays, counted once for the removal and
            once for the re-adding; exact: ``exact_work`` of the recomputed cells), ``steps``
            (cells the fused Bresenham walk visited; else ``work``), ``work_full`` (the work of
            the last full computation), ``seconds`` (the whole call, copies to the Result
            included), ``rays`` / ``cells`` (light-ray or light-cell pairs recomputed),
            ``changed_cells``, ``boxes``, ``shaded_cells``, ``memory_bytes``,
            ``memory_cap_bytes``, ``log_frames``, ``frames_since_full``, ``undo``, ``frame``
            (the index of this run) and ``device``.

            ``shading`` and ``per_light`` belong to the Result; ``result.blackboard`` is the
            propagator's own blackboard, which later runs update in place.
        """
        start = time.perf_counter()
        change = self._take_pending()
        reason = "first" if self._outputs is None else ("forced" if full else None)
        plan = None
        if reason is None and change is not None and len(change.cells):
            plan = self._plan(change)
            if plan["large"]:
                reason = "large"
            elif change.undo_of is None and self._cap is not None:
                record_bytes = plan["record"].nbytes
                if self.memory_bytes + record_bytes > self._cap:
                    reason = "cap"
        if reason is not None:
            stats = self._run_full()
        elif plan is None:
            stats = self._no_change()
        else:
            stats = self._run_incremental(change, plan)
        if self._cap_arg is None and self._cap is None:
            self._cap = 2 * self.memory_bytes
        wp.synchronize_device(self.device)
        n_changed = 0 if change is None else int(len(change.cells))
        stats.update(
            reason=reason,
            changed_cells=n_changed,
            memory_bytes=self.memory_bytes,
            memory_cap_bytes=self._cap,
            log_frames=len(self._log),
            frame=self._runs,
            frames_since_full=self._frames_since_full,
            undo=change is not None and change.undo_of is not None,
            work_full=self._full_work,
            device=str(self.device),
        )
        self._runs += 1
        per_light, shading = self._result_arrays()
        result = make_result(self._dscene, self._blackboard, per_light, shading, scene=self._scene,
                             method=self.method, combine=self.combine, samples=self.samples, stats=stats)
        stats["seconds"] = time.perf_counter() - start
        return result

    def _result_arrays(self):
        """Copies of the output buffers that the Result owns (its ``numpy()`` arrays). One
        light's per-light and combined shading are one buffer (``propagate.shade``): one copy."""
        per_light, shading = self._outputs
        if per_light.ptr == shading.ptr:
            copy = _fresh_copy(shading)
            return copy.reshape(per_light.shape), copy
        return _fresh_copy(per_light), _fresh_copy(shading)

    # ------------------------------------------------------------------ internals: changes

    def _check_objects(self):
        """Find the background and check that the grid is the objects' rasterisation."""
        from .animation import scene_background
        from .objects import rasterize

        background = scene_background(self._scene)
        painted = rasterize(self._base_objects, self._grid, background)
        if not np.array_equal(painted, self._scene.absorption):
            raise ValueError("scene.absorption is not the rasterisation of scene.objects over the background "
                             f"{background}: objects cannot be moved; use update(absorption=...)")
        self._background = np.asarray(background, dtype=np.float32)

    def _moved(self, index: int, offset: np.ndarray):
        obj = self._base_objects[index]
        return obj.translated(tuple(float(v) for v in offset)) if np.any(offset) else obj

    def _object_window(self, obj):
        """Cells whose centres may lie inside ``obj`` (its bounds plus one cell), clipped."""
        lower, upper = obj.bounds()
        lo = np.clip(np.floor(np.asarray(lower, np.float64)) - 1, 0, self._grid).astype(np.int64)
        hi = np.clip(np.ceil(np.asarray(upper, np.float64)) + 1, 0, self._grid).astype(np.int64)
        if np.any(hi <= lo):
            return None
        return lo, hi

    def _repaint(self, window, objects):
        """Rasterise ``objects`` over the background inside ``window`` exactly as the whole grid
        would be; returns (flat cell ids, old values, new values) and writes the host grid."""
        lo, hi = window
        sub = np.empty(tuple(int(v) for v in hi - lo) + (3,), dtype=np.float32)
        sub[...] = self._background
        shift = tuple(float(-v) for v in lo)
        for obj in objects:
            olo, ohi = obj.bounds()
            if np.any(np.asarray(ohi) < lo - 1) or np.any(np.asarray(olo) > hi + 1):
                continue
            obj.translated(shift).rasterize_into(sub)
        region = tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))
        old = self._absorption[region]
        changed = np.any(sub != old, axis=-1)
        local = np.argwhere(changed)
        ids = np.ravel_multi_index(tuple((local + lo).T), self._grid).astype(np.int64)
        before, after = old[changed].copy(), sub[changed]
        old[...] = sub
        return ids, before, after

    def _take_pending(self) -> _Change | None:
        """Apply the pending change to the host grid and return what changed (None: nothing pending)."""
        flat = self._absorption.reshape(-1, 3)
        if self._pending_undo is not None:
            rec, self._pending_undo = self._pending_undo, None
            before = flat[rec.cells].copy()
            flat[rec.cells] = rec.before
            offsets_before = None if rec.offsets_before is None else self._offsets.copy()
            if rec.offsets_before is not None:
                self._set_offsets(rec.offsets_before)
            return _Change(rec.cells, before, rec.before, offsets_before, rec.offsets_before, undo_of=rec)
        if self._pending_grid is not None:
            new, self._pending_grid = self._pending_grid, None
            diff = np.flatnonzero(new.reshape(-1) != self._absorption.reshape(-1))
            cells = np.unique(diff // 3)
            before = flat[cells].copy()
            after = new.reshape(-1, 3)[cells].copy()
            self._absorption = new
            return _Change(cells.astype(np.int32), before, after, None, None)
        if self._pending_offsets:
            pending, self._pending_offsets = self._pending_offsets, {}
            offsets_before = self._offsets.copy()
            moves = [(i, off) for i, off in sorted(pending.items()) if not np.array_equal(off, self._offsets[i])]
            windows = []
            for i, off in moves:
                before = self._object_window(self._objects[i])
                self._objects[i] = self._moved(i, off)
                self._offsets[i] = off
                windows.extend(_join_windows(before, self._object_window(self._objects[i])))
            parts = [self._repaint(w, self._objects) for w in windows]
            return _merge(parts, offsets_before, self._offsets.copy())
        return None

    def _set_offsets(self, offsets: np.ndarray):
        for i, off in enumerate(offsets):
            if not np.array_equal(off, self._offsets[i]):
                self._objects[i] = self._moved(i, off)
        self._offsets = np.array(offsets, dtype=np.float64)

    # ------------------------------------------------------------------ internals: device work

    def _light_view(self, l: int | None, field_array):
        """What the cast helpers read from a DeviceScene, with ``field_array`` as the field, for
        light ``l`` alone (``None``: every light)."""
        ds = self._dscene
        if l is None or ds.n_lights == 1:
            view = SimpleNamespace(device=ds.device, shape_vec=ds.shape_vec, ray_ends=ds.ray_ends, ray_ends_np=ds.ray_ends_np,
                                   light_cells=ds.light_cells, light_positions=ds.light_positions,
                                   shape3=ds.shape3, n_cells=ds.n_cells, light_cells_np=ds.light_cells_np,
                                   n_lights=ds.n_lights, jitter=ds.jitter, threads=ds.threads,
                                   ray_steps=ds.ray_steps if self.method == "bresenham" else None)
        else:
            view = SimpleNamespace(device=ds.device, shape_vec=ds.shape_vec, ray_ends=ds.ray_ends, ray_ends_np=ds.ray_ends_np,
                                   light_cells=ds.light_cells[l:l + 1], light_positions=ds.light_positions[l:l + 1],
                                   shape3=ds.shape3, n_cells=ds.n_cells, light_cells_np=ds.light_cells_np[l:l + 1],
                                   n_lights=1, jitter=ds.jitter, threads=ds.threads,
                                   ray_steps=ds.ray_steps[l:l + 1] if self.method == "bresenham" else None)
        view.absorption = field_array
        view.extinction = field_array
        view.box_lo, view.box_hi = wp.vec3i(*self._box[0]), wp.vec3i(*self._box[1])
        view.bricks = self._bricks
        return view

    def _board_view(self, l: int):
        bb = self._blackboard
        if bb.n_lights == 1:
            return bb
        return SimpleNamespace(records=bb.records[l:l + 1])

    def _field_of(self, absorption_rows: np.ndarray) -> np.ndarray:
        """The field the method's kernels read, of these absorption rows (a host array the caller
        uploads as a new device array)."""
        if self.method == "bresenham":
            return np.ascontiguousarray(absorption_rows, dtype=np.float32)
        return extinction_of(absorption_rows)

    def _ray_work(self, l: int, rays: wp.array) -> int:
        """Upper bound of the cells the rays ``rays`` of light ``l`` walk (their full lengths)."""
        if not self.device.is_cpu:
            return 0
        ends = self._dscene.ray_ends_np[rays.numpy()]
        return int((np.abs(ends - self._dscene.light_cells_np[l]).max(axis=1) + 1).sum())

    def _sum_counts(self) -> int:
        """Total of the blackboard's ray counts (every deposit adds or removes one)."""
        bb = self._blackboard
        if not self.device.is_cuda:  # a view of the host array: NumPy's sum is the fastest here
            return int(bb.records.numpy()[..., 3].astype(np.int64).sum())
        threads = min(bb.n_cells, 4096)
        per_thread = -(-bb.n_cells // threads)
        block_stride, item_stride = (1, threads) if self.device.is_cuda else (per_thread, 1)
        total = wp.zeros(1, dtype=wp.int64, device=self.device)
        wp.launch(ka.sum_counts, dim=(bb.n_lights, threads), inputs=[bb.records, per_thread, block_stride, item_stride],
                  outputs=[total], device=self.device)
        return int(total.numpy()[0])

    def _changed_mask(self, cells: np.ndarray, value: int) -> wp.array:
        """The persistent per-cell flags of changed cells (Bresenham selection): set ``cells``
        to ``value`` (1 before the selection, 0 after, so that it is all zeros between frames)."""
        if self._mask is None:
            self._mask = wp.zeros(self._dscene.n_cells, dtype=wp.uint8, device=self.device)
        ids = wp.array(cells.astype(np.int32), dtype=wp.int32, device=self.device)
        wp.launch(ka.fill_uint8, dim=len(cells), inputs=[ids, wp.uint8(value)], outputs=[self._mask],
                  device=self.device)
        return self._mask

    def _plan(self, change: _Change) -> dict:
        """Boxes, per-light selections and the shading window of a change (no blackboard write)."""
        ds = self._dscene
        coords = np.stack(np.unravel_index(change.cells.astype(np.int64), self._shape3), axis=1)
        boxes = change.undo_of.boxes if change.undo_of is not None else changed_boxes(coords)
        lo, hi = dilate(boxes)
        windows = [shadow_window(p, lo, hi, self._shape3) for p in self._origins]
        window = _union_window(windows)
        if change.undo_of is not None:
            selection = list(change.undo_of.selection)
        else:
            box_lo = wp.array(lo.astype(np.float32), dtype=wp.vec3, device=self.device)
            box_hi = wp.array(hi.astype(np.float32), dtype=wp.vec3, device=self.device)
            selection = []
            if self.method == "bresenham":
                counts = wp.zeros(ds.n_lights, dtype=wp.int32, device=self.device)
                ids = wp.empty((ds.n_lights, ds.n_rays), dtype=wp.int32, device=self.device)
                changed = self._changed_mask(change.cells, 1)
                # CPU threads take whole lights (each light's list is appended to by one thread)
                parallel_launch(ka.select_rays, dim=(ds.n_lights, ds.n_rays),
                                inputs=[ds.light_cells, ds.ray_ends, ds.shape_vec, box_lo, box_hi, changed],
                                outputs=[counts, ids], device=self.device,
                                threads=threads_for(ds.n_lights * ds.n_rays, "cells", ds.threads),
                                sliced={"light_cells": 0, "counts": 0, "ray_ids": 0})
                self._changed_mask(change.cells, 0)
                n_sel = counts.numpy()
                selection = [wp.clone(ids[l][: int(n_sel[l])]) for l in range(ds.n_lights)]
            else:
                for l, w in enumerate(windows):
                    n_window = _volume(w)
                    if n_window == 0:
                        selection.append(wp.empty(0, dtype=wp.int32, device=self.device))
                        continue
                    count = wp.zeros(1, dtype=wp.int32, device=self.device)
                    ids = wp.empty(n_window, dtype=wp.int32, device=self.device)
                    wp.launch(ka.select_cells, dim=n_window,
                              inputs=[wp.vec3(*self._origins[l]), ds.shape_vec, wp.vec3i(*w[0]),
                                      wp.vec3i(*np.subtract(w[1], w[0])), box_lo, box_hi],
                              outputs=[count, ids], device=self.device)
                    selection.append(wp.clone(ids[: int(count.numpy()[0])]))
        n_selected = sum(int(ids.shape[0]) for ids in selection)
        if self.method == "bresenham":
            large = n_selected > MAX_RAY_FRACTION * ds.n_lights * ds.n_rays
        else:
            large = n_selected >= ds.n_lights * ds.n_cells
        record = ChangeRecord(frame=self._runs, cells=change.cells.astype(np.int32), before=change.before,
                              after=change.after, offsets_before=change.offsets_before,
                              offsets_after=change.offsets_after, boxes=boxes, selection=selection,
                              window=window)
        return {"boxes": boxes, "selection": selection, "window": window, "large": large, "record": record,
                "n_selected": n_selected}

    def _upload_full(self):
        """Upload the method's field of the whole host grid as a new array (as DeviceScene does)."""
        flat = self._absorption.reshape(self._dscene.n_cells, 3)
        self._field = wp.array(self._field_of(flat), dtype=wp.vec3, device=self.device)
        if self.method == "exact":
            occupied = np.any(self._absorption > 0, axis=-1).reshape(self._shape3)
            self._slice_counts = [occupied.sum(axis=tuple(a for a in range(3) if a != axis)).astype(np.int64)
                                  for axis in range(3)]
            self._brick_counts = np.zeros(brick_count(self._shape3), np.int64)
            np.add.at(self._brick_counts, _brick_of(np.nonzero(occupied), self._shape3), 1)
            self._upload_bricks()
            self._box = self._box_of_counts()

    def _run_full(self) -> dict:
        ds, bb = self._dscene, self._blackboard
        self._upload_full()
        bb.zero()
        view = self._light_view(None, self._field)
        if self.method == "bresenham":
            cast_bresenham(view, bb, ds.all_rays)
            self._count_total = self._sum_counts()
            work = self._count_total
            rays, cells = ds.n_lights * ds.n_rays, 0
        else:
            cast_exact(view, bb, ds.all_cells, self.samples)
            work = exact_work(ds, None, self.samples)
            rays, cells = 0, ds.n_lights * ds.n_cells
        self._outputs = shade(ds, bb, self.combine, *(self._outputs or (None, None)))
        self._log.clear()
        self._full_work = work
        self._frames_since_full = 0
        return {"full": True, "work": int(work), "steps": int(work), "rays": rays, "cells": cells, "boxes": [],
                "shaded_cells": ds.n_cells}

    def _no_change(self) -> dict:
        self._frames_since_full += 1
        return {"full": False, "work": 0, "steps": 0, "rays": 0, "cells": 0, "boxes": [], "shaded_cells": 0}

    def _run_incremental(self, change: _Change, plan: dict) -> dict:
        ds, bb = self._dscene, self._blackboard
        old_field = self._field
        new_field = self._next_field(change)
        selection = plan["selection"]
        if self.method == "bresenham" and self.fused:
            steps = wp.zeros(3, dtype=wp.int64, device=self.device)
            for l, rays in enumerate(selection):
                if rays.shape[0]:
                    # CPU threads take slices of the rays, each adding into its own copy of this
                    # light's records (integers: summed exactly afterwards); only when the rays'
                    # work is large beside that copy, which costs a pass over the light's cells
                    threads = ds.threads if self._ray_work(l, rays) >= SPLIT_WORK_PER_CELL * ds.n_cells else 1
                    parallel_launch(ka.bresenham_update, dim=(rays.shape[0],),
                                    inputs=[old_field, new_field, ds.shape_vec, 0, ds.light_cells[l:l + 1],
                                            ds.ray_ends, rays],
                                    outputs=[bb.records[l:l + 1], steps], device=self.device, threads=threads,
                                    sliced={"ray_ids": 0}, partial=("records", "steps"))
            n_old, n_new, walked = (int(v) for v in steps.numpy())
            work = n_old + n_new
            self._count_total += n_new - n_old
            rays_done, cells_done = plan["n_selected"], 0
        elif self.method == "bresenham":
            for l, rays in enumerate(selection):
                cast_bresenham(self._light_view(l, old_field), self._board_view(l), rays, sign=-1)
            after_removal = self._sum_counts()
            for l, rays in enumerate(selection):
                cast_bresenham(self._light_view(l, new_field), self._board_view(l), rays, sign=+1)
            total = self._sum_counts()
            work = (self._count_total - after_removal) + (total - after_removal)
            walked = work
            self._count_total = total
            rays_done, cells_done = plan["n_selected"], 0
        else:
            self._update_box(change)
            work = 0
            for l, cells in enumerate(selection):
                view = self._light_view(l, new_field)
                cast_exact(view, self._board_view(l), cells, self.samples)
                if cells.shape[0]:
                    work += exact_work(view, cells.numpy(), self.samples)
            walked = work
            rays_done, cells_done = 0, plan["n_selected"]
        self._field = new_field  # the old one is dropped, unchanged
        del old_field
        shaded = self._shade_window(plan["window"])
        record = plan["record"]
        record.work = int(work)
        if change.undo_of is None:
            self._log.append(record)
        self._frames_since_full += 1
        return {"full": False, "work": int(work), "steps": int(walked), "rays": rays_done, "cells": cells_done,
                "boxes": plan["boxes"], "shaded_cells": shaded}

    def _next_field(self, change: _Change) -> wp.array:
        """The field after ``change``: a new array, a copy of the current field with the changed
        cells rewritten (double buffering: the removal pass reads the current one, which is
        never written, so a tape that recorded it still sees its values)."""
        ids = wp.array(change.cells.astype(np.int32), dtype=wp.int32, device=self.device)
        values = wp.array(self._field_of(change.after), dtype=wp.vec3, device=self.device)
        new_field = _fresh_copy(self._field)
        wp.launch(ka.scatter_vec3, dim=ids.shape[0], inputs=[ids, values], outputs=[new_field], device=self.device)
        return new_field

    def _box_of_counts(self):
        if not np.any(self._slice_counts[0]):
            return (0, 0, 0), (0, 0, 0)
        where = [np.flatnonzero(c) for c in self._slice_counts]
        return tuple(int(w[0]) for w in where), tuple(int(w[-1]) + 1 for w in where)

    def _update_box(self, change: _Change):
        """Exact mode: the absorbing cells' bounding box, kept exact (as ``absorbing_box`` of
        the whole grid would give it) from per-slice counts of absorbing cells."""
        was = np.any(change.before > 0, axis=-1)
        now = np.any(change.after > 0, axis=-1)
        flip = was != now
        if not np.any(flip):
            return
        coords = np.unravel_index(change.cells[flip].astype(np.int64), self._shape3)
        delta = np.where(now[flip], 1, -1)
        for axis in range(3):
            np.add.at(self._slice_counts[axis], coords[axis], delta)
        self._box = self._box_of_counts()
        np.add.at(self._brick_counts, _brick_of(coords, self._shape3), delta)
        self._upload_bricks()

    def _upload_bricks(self):
        """Exact mode: the brick field the march reads (``warp_mas.bricks``), from the per-brick
        counts (a new array each time, like the field)."""
        self._bricks = upload_bricks(self._brick_counts > 0, self._shape3, self.device)

    def _shade_window(self, window) -> int:
        ds, bb = self._dscene, self._blackboard
        n_window = _volume(window)
        if n_window == 0:
            return 0
        if n_window == ds.n_cells:
            shade(ds, bb, self.combine, *self._outputs)
            return n_window
        per_light, shading = self._outputs
        launch_shade(ds, bb, ds.light_radiance, scene_constants(ds, self.combine), per_light, shading,
                     window=tuple(tuple(int(v) for v in corner) for corner in window))
        return n_window


def _brick_of(coords, shape3) -> np.ndarray:
    """Flat brick index (``kernels.exact`` layout) of cells given as ``(z, y, x)`` index arrays."""
    nb = [-(-n // BRICK_SIZE) for n in shape3]
    z, y, x = (np.asarray(c, np.int64) // BRICK_SIZE for c in coords)
    return (z * nb[1] + y) * nb[2] + x


def _fresh_copy(array: wp.array) -> wp.array:
    """A new device array with the contents of ``array``. On the CPU the copy is made by NumPy
    and wrapped without a copy: NumPy reuses freed host memory, where a new Warp host array is
    fresh pages every time (about 5x slower for 25 MB here)."""
    if array.device.is_cuda:
        return wp.clone(array)
    return wp.array(np.array(array.numpy(), copy=True), dtype=array.dtype, device=array.device, copy=False)


def _join_windows(a, b) -> list:
    """The windows to repaint for an object's old window ``a`` and new window ``b`` (either may
    be None): their union box when it is no bigger than the two apart (a small move), else both."""
    windows = [w for w in (a, b) if w is not None]
    if len(windows) < 2:
        return windows
    lo, hi = np.minimum(a[0], b[0]), np.maximum(a[1], b[1])
    if np.prod(hi - lo) <= np.prod(a[1] - a[0]) + np.prod(b[1] - b[0]):
        return [(lo, hi)]
    return windows


def _merge(parts, offsets_before, offsets_after) -> _Change:
    """Join the (ids, before, after) of several repainted windows: a cell keeps its first
    ``before`` and last ``after``; cells that end where they started are dropped."""
    if not parts:
        empty = np.zeros(0, np.int32)
        return _Change(empty, np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), offsets_before,
                       offsets_after)
    ids = np.concatenate([p[0] for p in parts])
    before = np.concatenate([p[1] for p in parts]).reshape(-1, 3)
    after = np.concatenate([p[2] for p in parts]).reshape(-1, 3)
    cells, first = np.unique(ids, return_index=True)
    _, last_rev = np.unique(ids[::-1], return_index=True)
    last = len(ids) - 1 - last_rev
    before, after = before[first], after[last]
    keep = np.any(before != after, axis=-1)
    return _Change(cells[keep].astype(np.int32), before[keep], after[keep], offsets_before, offsets_after)
