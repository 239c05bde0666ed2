"""Kernels of the incremental propagator (``warp_mas.incremental``): which rays and cells a change
of the absorption grid can affect, and the small scatter / reduction / shading helpers.

A change is described by a few axis-aligned boxes of changed cells, already dilated by one cell
(float corners in grid coordinates, ``(z, y, x)``; 2D grids run as ``(1, ny, nx)`` slabs).

Why the tests are conservative:

* **Bresenham.** A ray from light cell ``P`` to boundary cell ``Q`` visits, at every step of its
  major axis, the cell whose minor coordinates are the rounded coordinates of the line from the
  centre of ``P`` to the centre of ``Q``; so every visited cell's centre lies within half a cell
  (per axis) of that line, and a ray that visits a cell of box ``[lo, hi)`` has a line that meets
  the closed box ``[lo, hi]``, at the parameter ``k / n`` of that step. ``select_rays`` clips the
  line to each box dilated by one cell (half a cell of margin), and looks at the cells of the
  steps in that range (closed form of the Bresenham recurrence, no walk from the start) against
  the exact mask of changed cells: a ray is recast only if it visits a changed cell. A ray that
  visits none has the same deposits (and the same early stop) before and after the change.
* **Exact.** A segment from the light to a sub-cell sample ``s`` of cell ``c`` (``|s - centre|``
  at most half a cell per axis) stays within ``t * 0.5 <= 0.5`` of the segment to the centre at
  every parameter ``t``; if it crosses a changed cell, the segment to the centre meets that cell
  dilated by half a cell. One cell of dilation covers it with margin.
* **Shading after Bresenham.** A cell whose blackboard entry changes is visited by a recast ray
  at or after a changed cell ``b``; with ``p`` the light cell centre, the segment from ``p`` to
  that cell's centre passes within one cell (per axis) of ``b``'s centre, i.e. through ``b``
  dilated by half a cell. So the same cell test (from the light cell centre) bounds the cells to
  re-shade.
"""

from typing import Any

import warp as wp

from .bresenham import axis_strides, bresenham_advance, bresenham_start, cell_index, factor
from .records import to_record, vec4l, vec4d
from .exact import clip_to_box


@wp.func
def segment_meets_boxes(
    p: wp.vec3, q: wp.vec3, box_lo: wp.array(dtype=wp.vec3), box_hi: wp.array(dtype=wp.vec3)
) -> bool:
    """Whether the segment ``p -> q`` meets any of the closed boxes ``[box_lo[b], box_hi[b]]``."""
    d = q - p
    for b in range(box_lo.shape[0]):
        span = clip_to_box(p, d, box_lo[b], box_hi[b])
        if span[0] <= span[1]:
            return True
    return False


@wp.func
def cell_centre(c: wp.vec3i) -> wp.vec3:
    return wp.vec3(float(c[0]) + 0.5, float(c[1]) + 0.5, float(c[2]) + 0.5)


@wp.func
def bresenham_moves(d: int, n: int, k: int) -> int:
    """Moves along an axis with ``|delta| = d`` in the first ``k`` steps of a Bresenham ray of
    ``n`` steps: ``floor((2 d k + n - 1) / (2 n))``. The closed form of the error recurrence of
    ``bresenham_deposit`` (``e = 2d - n``; move when ``e > 0``, then ``e -= 2n``; ``e += 2d``),
    checked against it exhaustively in the tests."""
    return (2 * d * k + n - 1) / (2 * n)


@wp.func
def ray_visits_mask(
    p: wp.vec3i,
    end: wp.vec3i,
    shape: wp.vec3i,
    box_lo: wp.array(dtype=wp.vec3),
    box_hi: wp.array(dtype=wp.vec3),
    changed: wp.array(dtype=wp.uint8),
) -> bool:
    """Whether the Bresenham ray ``p -> end`` visits a cell flagged in ``changed``.

    Only the steps where the line (cell centre to cell centre) is inside a box are looked at:
    a visited cell lies within half a cell of the line at its own major-axis step, so a flagged
    cell (inside a box dilated by one cell) is visited at a step ``k`` with ``k / n`` in the
    line's parameter range inside that box. The cell at step ``k`` comes from the closed form
    of the Bresenham recurrence, so the ray is not walked from its start.
    """
    d = wp.vec3i(wp.abs(end[0] - p[0]), wp.abs(end[1] - p[1]), wp.abs(end[2] - p[2]))
    sg = wp.vec3i(wp.sign(end[0] - p[0]), wp.sign(end[1] - p[1]), wp.sign(end[2] - p[2]))
    n = wp.max(wp.max(d[0], d[1]), d[2])
    if n == 0:
        return changed[cell_index(p, shape)] != wp.uint8(0)
    a = cell_centre(p)
    b = cell_centre(end)
    for bx in range(box_lo.shape[0]):
        span = clip_to_box(a, b - a, box_lo[bx], box_hi[bx])
        if span[0] <= span[1]:
            k0 = wp.max(int(wp.floor(span[0] * float(n))) - 1, 0)
            k1 = wp.min(int(wp.ceil(span[1] * float(n))) + 1, n)
            for k in range(k0, k1 + 1):
                c = wp.vec3i(
                    p[0] + sg[0] * bresenham_moves(d[0], n, k),
                    p[1] + sg[1] * bresenham_moves(d[1], n, k),
                    p[2] + sg[2] * bresenham_moves(d[2], n, k),
                )
                if changed[cell_index(c, shape)] != wp.uint8(0):
                    return True
    return False


@wp.kernel(enable_backward=False)
def select_rays(
    light_cells: wp.array(dtype=wp.vec3i),
    ray_ends: wp.array(dtype=wp.vec3i),
    shape: wp.vec3i,
    box_lo: wp.array(dtype=wp.vec3),
    box_hi: wp.array(dtype=wp.vec3),
    changed: wp.array(dtype=wp.uint8),
    counts: wp.array(dtype=wp.int32),
    ray_ids: wp.array2d(dtype=wp.int32),
):
    """For launch index ``(l, r)``: append ray ``r`` to light ``l``'s list when it visits a
    changed cell (``ray_visits_mask``). The order within a list is arbitrary; the fixed-point
    blackboard makes the result independent of it."""
    l, r = wp.tid()
    if ray_visits_mask(light_cells[l], ray_ends[r], shape, box_lo, box_hi, changed):
        slot = wp.atomic_add(counts, l, 1)
        ray_ids[l, slot] = r


@wp.kernel(enable_backward=False)
def bresenham_cells(
    light_cells: wp.array(dtype=wp.vec3i),
    ray_ends: wp.array(dtype=wp.vec3i),
    shape: wp.vec3i,
    cells: wp.array2d(dtype=wp.int32),
):
    """Test helper: the cells of ray ``r`` of light ``l`` at every step, from the closed form
    (``-1`` past the ray's end)."""
    l, r, k = wp.tid()
    p = light_cells[l]
    end = ray_ends[r]
    d = wp.vec3i(wp.abs(end[0] - p[0]), wp.abs(end[1] - p[1]), wp.abs(end[2] - p[2]))
    sg = wp.vec3i(wp.sign(end[0] - p[0]), wp.sign(end[1] - p[1]), wp.sign(end[2] - p[2]))
    n = wp.max(wp.max(d[0], d[1]), d[2])
    row = l * ray_ends.shape[0] + r
    if k > n:
        cells[row, k] = -1
    elif n == 0:
        cells[row, k] = cell_index(p, shape)
    else:
        c = wp.vec3i(p[0] + sg[0] * bresenham_moves(d[0], n, k), p[1] + sg[1] * bresenham_moves(d[1], n, k),
                     p[2] + sg[2] * bresenham_moves(d[2], n, k))
        cells[row, k] = cell_index(c, shape)


@wp.kernel(enable_backward=False)
def select_cells(
    origin: wp.vec3,
    shape: wp.vec3i,
    window_lo: wp.vec3i,
    window_shape: wp.vec3i,
    box_lo: wp.array(dtype=wp.vec3),
    box_hi: wp.array(dtype=wp.vec3),
    count: wp.array(dtype=wp.int32),
    cell_ids: wp.array(dtype=wp.int32),
):
    """For every cell of the window: append its flat index when the segment ``origin -> cell
    centre`` meets a box."""
    k = wp.tid()
    c = wp.vec3i(
        window_lo[0] + k / (window_shape[1] * window_shape[2]),
        window_lo[1] + (k / window_shape[2]) % window_shape[1],
        window_lo[2] + k % window_shape[2],
    )
    if segment_meets_boxes(origin, cell_centre(c), box_lo, box_hi):
        slot = wp.atomic_add(count, 0, 1)
        cell_ids[slot] = cell_index(c, shape)


@wp.kernel(enable_backward=False)
def bresenham_update(
    old_absorption: wp.array(dtype=wp.vec3),
    new_absorption: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    light: int,
    light_cells: wp.array(dtype=wp.vec3i),
    ray_ends: wp.array(dtype=wp.vec3i),
    ray_ids: wp.array(dtype=wp.int32),
    records: wp.array2d(dtype=vec4l),
    steps: wp.array(dtype=wp.int64),
):
    """Replace the contribution of ray ``ray_ids[r]`` of light ``light``: what it deposited under
    the old absorption is taken out and what it deposits under the new one is put in, in one
    walk (the paper's "continue the propagation from any position").

    The walk is ``warp_mas.kernels.bresenham.bresenham_deposit``'s (the same ``bresenham_start``
    and ``bresenham_advance``), carrying both
    transmittances; each step writes only the difference of the two deposits (fixed-point
    integers), so the cells before the first changed one, where both are equal, get no atomic
    at all. The blackboard ends exactly as after ``sign=-1`` with the old and ``sign=+1`` with the
    new absorption. ``steps`` accumulates ``[old ray's steps, new ray's steps, cells walked]``.
    """
    r = wp.tid()
    p = light_cells[light]
    d, s, n, e = bresenham_start(p, ray_ends[ray_ids[r]])
    t_old = wp.vec3(1.0, 1.0, 1.0)
    t_new = wp.vec3(1.0, 1.0, 1.0)
    alive_old = int(1)
    alive_new = int(1)
    n_old = wp.int64(0)
    n_new = wp.int64(0)
    walked = wp.int64(0)
    zero = vec4l(wp.int64(0))
    stride = axis_strides(s, shape)
    c = cell_index(p, shape)
    for _step in range(n + 1):
        walked += wp.int64(1)
        delta = zero
        if alive_old == 1:
            t_old = wp.cw_mul(t_old, factor(old_absorption[c]))
            delta = delta - to_record(t_old)
            n_old += wp.int64(1)
            if t_old[0] == 0.0 and t_old[1] == 0.0 and t_old[2] == 0.0:
                alive_old = 0
        if alive_new == 1:
            t_new = wp.cw_mul(t_new, factor(new_absorption[c]))
            delta = delta + to_record(t_new)
            n_new += wp.int64(1)
            if t_new[0] == 0.0 and t_new[1] == 0.0 and t_new[2] == 0.0:
                alive_new = 0
        if delta[0] != wp.int64(0) or delta[1] != wp.int64(0) or delta[2] != wp.int64(0) or delta[3] != wp.int64(0):
            wp.atomic_add(records, light, c, delta)
        if alive_old == 0 and alive_new == 0:
            break
        p, c, e = bresenham_advance(p, c, e, d, s, stride, n)
    wp.atomic_add(steps, 0, n_old)
    wp.atomic_add(steps, 1, n_new)
    wp.atomic_add(steps, 2, walked)


@wp.kernel(enable_backward=False)
def scatter_vec3(ids: wp.array(dtype=wp.int32), values: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    """``out[ids[i]] = values[i]`` (``out`` is a fresh copy; recorded arrays are never written)."""
    i = wp.tid()
    out[ids[i]] = values[i]


@wp.kernel(enable_backward=False)
def fill_uint8(ids: wp.array(dtype=wp.int32), value: wp.uint8, out: wp.array(dtype=wp.uint8)):
    """``out[ids[i]] = value``."""
    i = wp.tid()
    out[ids[i]] = value


@wp.kernel(enable_backward=False)
def sum_counts(records: wp.array2d(dtype=Any), per_thread: int, block_stride: int, item_stride: int,
               total: wp.array(dtype=wp.int64)):
    """``total[0] +=`` the sum of the records' counts. Thread ``(l, t)`` sums ``per_thread`` entries of row ``l``,
    ``t * block_stride + i * item_stride``: contiguous blocks on the CPU (``item_stride = 1``),
    interleaved (coalesced) on a GPU (``block_stride = 1``, ``item_stride`` = thread count)."""
    l, t = wp.tid()
    s = wp.int64(0)
    n = records.shape[1]
    for i in range(per_thread):
        c = t * block_stride + i * item_stride
        if c < n:
            s += wp.int64(records[l, c][3])
    wp.atomic_add(total, 0, s)


# Both record formats instantiated at import, so that no launch (from several CPU threads at
# once, warp_mas.threads) creates an overload of a generic kernel.
for _records in (vec4l, vec4d):
    wp.overload(sum_counts, {"records": wp.array2d(dtype=_records)})
