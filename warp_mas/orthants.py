"""Bresenham rays grouped by where their end lies around the light: scatters that CPU threads
can run at the same time without sharing memory.

A Bresenham ray moves monotonically along every axis, and along each axis it has made, at
every step, a number of moves that grows with that axis's distance (the closed form
``floor((2 d k + n - 1) / (2 n))``). So a ray from light cell ``L`` to end cell ``E``

* with ``E_i >= L_i`` only visits cells with ``p_i >= L_i`` (and one with ``E_i < L_i`` only
  cells with ``p_i <= L_i``), and
* with ``|E_a - L_a| >= |E_b - L_b|`` only visits cells with ``|p_a - L_a| >= |p_b - L_b|``.

Group a light's rays by the side of ``L`` their end lies on along every axis the grid extends
in, and by which of each pair of axes they move further along: 8 groups in 2D, 64 codes (48
non-empty orders) in 3D. Two groups then share no cell except on the light's planes
``p_i == L_i`` and its diagonals ``|p_a - L_a| == |p_b - L_b|``. The deposit kernel
(``warp_mas.kernels.bresenham.bresenham_deposit``, ``spill_index``) writes the cells of those
planes and diagonals to a small ``spill`` array instead (``spill_size``: a few times the area
of a face per light); each thread has its own, and they are added into the blackboard
afterwards (integers: exact, in any order). The rest goes straight into the blackboard, and no
two threads ever write the same record: the blackboard is bit-identical to a one-thread cast.

Different lights never share a record, so the tasks are (light, group) pairs, handed out
largest first (their work is the summed ray lengths). How far this scales depends on the
light: under the ceiling of the 128^3 benchmark room the largest of its 48 groups holds 9% of
the steps (at most about 10x), near the top of the 2D 1024^2 room the largest of 8 holds 33%
(at most 3x).
"""

from __future__ import annotations

import functools

import numpy as np
import warp as wp

from . import threads as th
from .deposit import deposit_launch
from .kernels import bresenham as kb
from .rays import boundary_cells, volume_shape

#: No axis flagged: the plain deposit (spill = the records themselves).
NO_SPLIT = (0, 0, 0)


def split_axes(shape3) -> tuple[int, int, int]:
    """The finest split: 2 (by side, and pairwise by distance) for every axis with more than
    one cell, 0 for the others."""
    return tuple(2 * int(n > 1) for n in shape3)


def candidate_splits(shape3) -> list[tuple[int, int, int]]:
    """The splits :func:`choose_split` weighs: by side only (planes), then with the diagonals
    of the last two axes, then of every pair (3D)."""
    extended = [i for i in range(3) if shape3[i] > 1]
    sides = tuple(int(n > 1) for n in shape3)
    out = [sides]
    if len(extended) >= 2:
        out.append(tuple(2 if i in extended[-2:] else sides[i] for i in range(3)))
    if len(extended) == 3:
        out.append(split_axes(shape3))
    return out


#: CPU cost of a cast under each diagonal split, relative to the split by planes only, by the
#: number of axes the grid extends in and of axis pairs whose diagonals spill. Measured at 3D
#: 128^3 and 2D 1024^2 with the strip-mined deposit, every task of the split cast on one thread,
#: alternated with the plain cast (two runs): planes only 1.07-1.14x the plain cast (the spill
#: test until a ray leaves the planes, a launch per task, the spills' sums); in 2D the diagonal
#: split 1.20-1.24x (1.13x the planes); in 3D one pair 1.41-1.43x (1.25x the planes), all
#: three 1.74-1.85x (1.6x the planes): a ray that may meet a diagonal again is tested at every
#: step and does not get the strips.
SPLIT_COST = {(2, 1): 1.13, (3, 1): 1.25, (3, 3): 1.6}


def split_cost(axes) -> float:
    """:data:`SPLIT_COST` of a split (its flagged axes are the axes the grid extends in); 1 for
    planes only."""
    pairs = diagonal_pairs(axes)
    return 1.0 if pairs == 0 else SPLIT_COST[(sum(1 for a in axes if a), pairs)]


def diagonal_pairs(axes) -> int:
    coned = sum(1 for a in axes if a > 1)
    return coned * (coned - 1) // 2


def makespan(work: list[int], threads: int) -> int:
    """The longest thread's work when tasks of ``work`` (largest first) go to whichever thread
    is least loaded, as the pool hands them out."""
    loads = [0] * max(1, threads)
    for w in sorted(work, reverse=True):
        loads[loads.index(min(loads))] += w
    return max(loads)


def choose_split(grid, light_cells: np.ndarray, threads: int):
    """``(axes, tasks)`` of the candidate split with the shortest estimated time on
    ``threads`` threads (:data:`SPLIT_COST` times the makespan): more groups balance more
    threads, but a diagonal split tests every step of a ray for spill cells."""
    best = None
    for axes in candidate_splits(volume_shape(grid)):
        work = tasks_of_all_rays(grid, light_cells, axes)
        estimate = split_cost(axes) * makespan([w for w, _l, _ids in work], threads)
        if best is None or estimate < best[0]:
            best = (estimate, axes, work)
    return best[1], best[2]


def tasks(light_cells: np.ndarray, ray_ends: np.ndarray, ray_ids: np.ndarray, axes) -> list[tuple]:
    """``(work, light, ids)`` for every non-empty (light, group), largest work first.

    A group is the side of the light that a ray's end lies on along each flagged axis and,
    for each pair of axes flagged 2, which of the two the ray moves further along. ``ids`` are the group's ray ids in their original order (neighbouring rays stay
    neighbours, which keeps the deposits' cache locality); ``work`` their summed lengths.
    """
    ends = ray_ends[ray_ids]
    coned = [i for i in range(3) if axes[i] > 1]
    out = []
    for l, home in enumerate(light_cells):
        code = np.zeros(len(ray_ids), np.int64)
        for i in range(3):
            if axes[i]:
                code |= (ends[:, i] >= home[i]).astype(np.int64) << i
        distance = np.abs(ends - home)
        for j, (a, b) in enumerate((a, b) for a in coned for b in coned if a < b):
            code |= (distance[:, a] >= distance[:, b]).astype(np.int64) << (3 + j)
        length = distance.max(axis=1) + 1
        for group in np.unique(code):
            chosen = code == group
            out.append((int(length[chosen].sum()), l, np.ascontiguousarray(ray_ids[chosen], dtype=np.int32)))
    out.sort(key=lambda task: -task[0])
    return out


#: The diagonal parts of a spill row: (axis a, axis b, third axis c), in ``spill_index`` order.
DIAGONALS = ((0, 1, 2), (0, 2, 1), (1, 2, 0))


def spill_size(shape3) -> int:
    """Entries of one light's spill row (``kernels.bresenham.spill_index``): the three light
    planes, then two diagonals for each pair of axes."""
    n = [int(v) for v in shape3]
    planes = n[1] * n[2] + n[0] * n[2] + n[0] * n[1]
    return planes + sum(2 * n[a] * n[c] for a, _b, c in DIAGONALS)


@functools.lru_cache(maxsize=16)
def _tasks_of_all_rays(grid: tuple, light_cells_bytes: bytes, n_lights: int, axes: tuple) -> list[tuple]:
    light_cells = np.frombuffer(light_cells_bytes, np.int32).reshape(n_lights, 3)
    ends = boundary_cells(grid)
    return tasks(light_cells, ends, np.arange(len(ends), dtype=np.int32), axes)


def tasks_of_all_rays(grid, light_cells: np.ndarray, axes=None) -> list[tuple]:
    """:func:`tasks` for every ray of a grid (``(ny, nx)`` or ``(nz, ny, nx)``; ``axes``
    default :func:`split_axes`), kept for the last few grids, light sets and splits (the
    grouping depends on nothing else)."""
    cells = np.ascontiguousarray(light_cells, np.int32)
    grid = tuple(int(n) for n in grid)
    axes = split_axes(volume_shape(grid)) if axes is None else tuple(int(a) for a in axes)
    return _tasks_of_all_rays(grid, cells.tobytes(), len(cells), axes)


def _reduce_planes(records: np.ndarray, spills: list[np.ndarray], light_cells: np.ndarray, shape3, axes):
    """Add every spill (``(n_lights, spill_size, 4)`` int64) into the cells of ``records``
    (``(n_lights, n_cells, 4)``) it stands for, and zero it. A cell that lies on several planes
    or diagonals is in the first one's part only, so nothing is added twice."""
    n = grid = tuple(int(v) for v in shape3)
    planes = [(0, (n[1], n[2])), (n[1] * n[2], (n[0], n[2])), (n[1] * n[2] + n[0] * n[2], (n[0], n[1]))]
    for spill in spills:
        for l, home in enumerate(light_cells):
            target = records[l].reshape(grid + (4,))
            for i in range(3):
                if axes[i]:
                    start, shape = planes[i]
                    source = spill[l, start:start + shape[0] * shape[1]]
                    t = target[(slice(None),) * i + (int(home[i]),)]
                    np.add(t, source.reshape(shape + (4,)), out=t)
                    source.fill(0)
            base = sum(a * b for _s, (a, b) in planes)
            for a, b, c in DIAGONALS:
                size = 2 * n[a] * n[c]
                if axes[a] > 1 and axes[b] > 1:
                    source = spill[l, base:base + size].reshape(2, n[a], n[c], 4)
                    along = np.arange(n[a])
                    for k, sign in ((0, 1), (1, -1)):
                        other = int(home[b]) + sign * (along - int(home[a]))
                        inside = (other >= 0) & (other < n[b])
                        index = [None] * 3
                        index[a], index[b] = along[inside][:, None], other[inside][:, None]
                        index[c] = np.arange(n[c])[None, :]
                        target[tuple(index)] += source[k, along[inside]]
                    source.fill(0)
                base += size


#: Spill entries below which ``_combine_spills`` adds on the calling thread alone.
SERIAL_ENTRIES = 1 << 16


def _combine_spills(spills: list[np.ndarray], shape3, axes, threads: int) -> np.ndarray:
    """Add every spill (``(n_lights, spill_size, 4)``) into the first, zeroing the others, in
    slices on ``threads`` threads, so that one pass scatters them into the blackboard instead of
    one serial pass per thread. Only the part a split can write is read: the planes, and the
    diagonals when a pair is flagged (integers: exact in any order)."""
    first = spills[0]
    if len(spills) == 1:
        return first
    parts = spill_parts(shape3, axes)
    if sum(hi - lo for lo, hi in parts) * first.shape[0] < SERIAL_ENTRIES:
        threads = 1  # handing a few rows to another thread costs more than adding them
    pieces = [(lo + a, lo + b) for lo, hi in parts for a, b in th.bounds(hi - lo, max(1, threads))]

    def add(_worker, k):
        lo, hi = pieces[k]
        for other in spills[1:]:
            np.add(first[:, lo:hi], other[:, lo:hi], out=first[:, lo:hi])
            other[:, lo:hi].fill(0)

    th.run_pieces(len(pieces), add, max(1, threads))
    return first


def spill_parts(shape3, axes) -> list[tuple[int, int]]:
    """The ``[lo, hi)`` ranges of a spill row that a split along ``axes`` can write: the plane
    of each flagged axis, and the diagonals of each pair flagged 2 (``spill_index``'s layout).
    A 2D grid's split flags y and x: two rows of cells, not the z "plane", which is the whole
    grid."""
    n = [int(v) for v in shape3]
    sizes = [n[1] * n[2], n[0] * n[2], n[0] * n[1]] + [2 * n[a] * n[c] for a, _b, c in DIAGONALS]
    flagged = [axes[i] != 0 for i in range(3)] + [axes[a] > 1 and axes[b] > 1 for a, b, _c in DIAGONALS]
    starts = np.concatenate([[0], np.cumsum(sizes)])
    return [(int(starts[k]), int(starts[k + 1])) for k in range(len(sizes)) if flagged[k] and sizes[k]]


def cast_in_groups(absorption: wp.array, shape3, light_cells: wp.array, light_cells_np: np.ndarray,
                   ray_ends: wp.array, ray_ends_np: np.ndarray, ray_ids: wp.array, sign: int,
                   records: wp.array, ray_steps: wp.array, threads: int, grid=None):
    """Cast the rays ``ray_ids`` of every light (as ``bresenham_deposit`` over ``(n_lights,
    n_ids)``) on CPU threads, one (light, group) task at a time per thread. ``grid`` (the
    scene's shape) says that the ids are every ray of that grid in order: their grouping is
    then cached, and the split chosen among :func:`candidate_splits` for the thread count."""
    device = records.device
    shape_vec = wp.vec3i(*shape3)
    if grid is not None:
        axes, work = choose_split(grid, light_cells_np, threads)
    else:  # a subset (incremental): the planes, whose test costs nothing
        axes = candidate_splits(shape3)[0]
        work = tasks(light_cells_np, ray_ends_np, ray_ids.numpy(), axes)
    workers = min(threads, len(work))
    host = records.numpy()
    if not host.flags.c_contiguous:
        raise ValueError("the records must be a contiguous array")
    spills = [th.take_buffer((host.shape[0], spill_size(shape3), 4), host.dtype) for _ in range(workers)]
    spill_arrays = [wp.array(s, dtype=records.dtype, device=device, copy=False) for s in spills]
    wp.load_module(kb.bresenham_deposit.module, device=device)
    ids_arrays = [wp.array(ids, dtype=wp.int32, device=device) for _w, _l, ids in work]

    def run(worker, k):
        _w, l, ids = work[k]
        kernel, dim, inputs, outputs, _sliced = deposit_launch(
            absorption, shape_vec, light_cells[l:l + 1], ray_ends, ids_arrays[k], sign, axes, records[l:l + 1],
            spill_arrays[worker][l:l + 1], ray_steps[l:l + 1])
        wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=device, record_tape=False)

    th.run_pieces(len(work), run, workers)
    _reduce_planes(host, [_combine_spills(spills, shape3, axes, workers)], light_cells_np, shape3, axes)
    del spill_arrays
    for s in spills:
        th.give_back_buffer(s)
