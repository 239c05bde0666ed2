"""Bresenham rays grouped by the orthant of their end around the light: scatters that CPU
threads can run at the same time without sharing memory.

A Bresenham ray moves monotonically along every axis, so a ray from light cell ``L`` to an end
cell ``E`` with ``E_i >= L_i`` only visits cells with ``p_i >= L_i``, and one with ``E_i < L_i``
only cells with ``p_i <= L_i``. Group a light's rays by the side of ``L`` their end lies on,
along every axis the grid extends in (4 groups in 2D, 8 in 3D): two groups then share no cell
except on the light's planes ``p_i == L_i``. The deposit kernel
(``warp_mas.kernels.bresenham.bresenham_deposit``) writes the cells of those planes to a small
``spill`` array instead (the three planes of each light, ``spill_size``); each thread has its
own, and they are added into the blackboard's planes afterwards (integers: exact, in any
order). The rest goes straight into the
blackboard, and no two threads ever write the same record: the blackboard is bit-identical
to a one-thread cast.

Different lights never share a record, so the tasks are (light, group) pairs, handed out
largest first (their work is the summed ray lengths). How far this scales depends on the
light: one in the middle of a 3D room gives 8 groups of similar work, one in a corner one.
"""

from __future__ import annotations

import functools

import numpy as np
import warp as wp

from . import threads as th
from .kernels import bresenham as kb
from .rays import boundary_cells, volume_shape

#: No axis flagged: the plain deposit (spill = the records themselves).
NO_SPLIT = (0, 0, 0)


def split_axes(shape3) -> tuple[int, int, int]:
    """The axes the groups split along: every axis with more than one cell."""
    return tuple(int(n > 1) for n in shape3)


def tasks(light_cells: np.ndarray, ray_ends: np.ndarray, ray_ids: np.ndarray, axes) -> list[tuple]:
    """``(work, light, ids)`` for every non-empty (light, group), largest work first.

    ``ids`` are the ray ids of the group in their original order (neighbouring rays stay
    neighbours, which keeps the deposits' cache locality); ``work`` their summed lengths.
    """
    ends = ray_ends[ray_ids]
    out = []
    for l, home in enumerate(light_cells):
        code = np.zeros(len(ray_ids), np.int64)
        for i in range(3):
            if axes[i]:
                code |= (ends[:, i] >= home[i]).astype(np.int64) << i
        length = np.abs(ends - home).max(axis=1) + 1
        for group in np.unique(code):
            chosen = code == group
            out.append((int(length[chosen].sum()), l, np.ascontiguousarray(ray_ids[chosen], dtype=np.int32)))
    out.sort(key=lambda task: -task[0])
    return out


def spill_size(shape3) -> int:
    """Entries of one light's spill row: the three light planes (``kernels.bresenham.spill_index``)."""
    nz, ny, nx = (int(n) for n in shape3)
    return ny * nx + nz * nx + nz * ny


@functools.lru_cache(maxsize=8)
def _tasks_of_all_rays(grid: tuple, light_cells_bytes: bytes, n_lights: int) -> list[tuple]:
    light_cells = np.frombuffer(light_cells_bytes, np.int32).reshape(n_lights, 3)
    ends = boundary_cells(grid)
    return tasks(light_cells, ends, np.arange(len(ends), dtype=np.int32), split_axes(volume_shape(grid)))


def tasks_of_all_rays(grid, light_cells: np.ndarray) -> list[tuple]:
    """:func:`tasks` for every ray of a grid (``(ny, nx)`` or ``(nz, ny, nx)``), kept for the
    last few grids and light sets (the grouping depends on nothing else)."""
    cells = np.ascontiguousarray(light_cells, np.int32)
    return _tasks_of_all_rays(tuple(int(n) for n in grid), cells.tobytes(), len(cells))


def _reduce_planes(records: np.ndarray, spills: list[np.ndarray], light_cells: np.ndarray, shape3, axes):
    """Add every spill (``(n_lights, spill_size, 4)`` int64) into the light planes of
    ``records`` (``(n_lights, n_cells, 4)``) and zero it (a cell on several planes is in the
    first one's part only)."""
    nz, ny, nx = grid = tuple(int(n) for n in shape3)
    parts = [(0, (ny, nx)), (ny * nx, (nz, nx)), (ny * nx + nz * nx, (nz, ny))]
    for spill in spills:
        for l, home in enumerate(light_cells):
            target = records[l].reshape(grid + (4,))
            for i in range(3):
                if axes[i]:
                    start, shape = parts[i]
                    source = spill[l, start:start + shape[0] * shape[1]]
                    t = target[(slice(None),) * i + (int(home[i]),)]
                    np.add(t, source.reshape(shape + (4,)), out=t)
                    source.fill(0)


def cast_in_groups(transmission: wp.array, shape3, light_cells: wp.array, light_cells_np: np.ndarray,
                   ray_ends: wp.array, ray_ends_np: np.ndarray, ray_ids: wp.array, sign: int,
                   records: wp.array, ray_steps: wp.array, threads: int, grid=None):
    """Cast the rays ``ray_ids`` of every light (as ``bresenham_deposit`` over ``(n_lights,
    n_ids)``) on CPU threads, one (light, group) task at a time per thread. ``grid`` (the
    scene's shape) says that the ids are every ray of that grid in order: their grouping is
    then cached."""
    device = records.device
    axes = split_axes(shape3)
    shape_vec = wp.vec3i(*shape3)
    if grid is not None:
        work = tasks_of_all_rays(grid, light_cells_np)
    else:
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
        wp.launch(kb.bresenham_deposit, dim=(1, len(ids)),
                  inputs=[transmission, shape_vec, light_cells[l:l + 1], ray_ends, ids_arrays[k], wp.int64(sign),
                          wp.vec3i(*axes)],
                  outputs=[records[l:l + 1], spill_arrays[worker][l:l + 1], ray_steps[l:l + 1]], device=device,
                  record_tape=False)

    th.run_pieces(len(work), run, workers)
    _reduce_planes(host, spills, light_cells_np, shape3, axes)
    del spill_arrays
    for s in spills:
        th.give_back_buffer(s)
