"""Exact-length traversal (Amanatides-Woo): Beer-Lambert along the segment light -> sample.

For every cell and light, one segment per sub-cell sample runs from the light position to the
sample point (the cell centre when there is one sample). The segment is walked cell by cell; in
each cell the exact length ``l`` of the segment inside it multiplies that cell's extinction
``sigma = -ln(1 - a)`` (opaque cells carry ``OPAQUE_EXTINCTION``, finite so that a segment
of zero length through one adds 0, not NaN). The march returns only the additive optical depth ``tau`` (no state is
multiplied across iterations), and ``exp(-tau)`` is applied after it, which keeps the loop
differentiable (see docs/warp-notes.md) and makes the transmittance ``prod (1 - a) ** l`` exact.

A 2D grid runs as ``(1, ny, nx)`` with every point at ``z = 0.5``: no segment moves along z.
"""

import numpy as np
import warp as wp

from .records import float_record, vec4d
from .walk import clip_segment, step_axis, step_cross, step_end, step_jump, walk_begin, walk_misses

#: Golden-ratio based R2 sequence constants (Roberts 2018) for stratified sub-cell samples.
R2_A1 = wp.constant(0.7548776662466927)
R2_A2 = wp.constant(0.5698402909980532)
R2_A3 = wp.constant(0.4301597090019468)

#: Optical depth beyond which ``exp(-tau)`` rounds to 0 in float32 (exp(-104) < 1.4e-45).
DARK_DEPTH = wp.constant(104.0)
#: What a walk that stopped early in the dark returns: large enough that ``exp(-tau)`` is 0.
OPAQUE_DEPTH = wp.constant(1.0e30)

#: Edge of the bricks of cells whose emptiness lets the march jump across them: 2**BRICK_SHIFT.
#: Measured at 128^3 (one light, exact): 8 gave 1.1x, 16 gave 1.3x on a dense room and 2.5x on a
#: nearly empty grid, 32 about the same on the room and 4x on the empty grid; 16 keeps the
#: occupancy fine enough for scenes of many small objects.
BRICK_SIZE = 16
BRICK_SHIFT = wp.constant(4)
BRICK = wp.constant(BRICK_SIZE)

@wp.func
def clip_with_axes(p: wp.vec3, d: wp.vec3, lo: wp.vec3, hi: wp.vec3):
    """``walk.clip_segment`` of the segment ``t`` in ``[0, 1]``."""
    return clip_segment(p, d, 1.0, lo, hi)


@wp.func
def clip_to_box(p: wp.vec3, d: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> wp.vec2:
    """``clip_with_axes`` without the axes."""
    span, _entry, _exit = clip_segment(p, d, 1.0, lo, hi)
    return span


@wp.func
def region_room(c: int, s: int, n: int, left: int, r: int) -> int:
    """Crossings along one axis that keep cell index ``c`` (moving by ``s``) inside the bricks
    from its own to ``r`` further ahead (``r = 0``: its own brick), on a grid of ``n`` cells
    along that axis, at most ``left``."""
    room = int(0)
    b = c >> BRICK_SHIFT
    if s > 0:
        room = wp.min((b + r + 1) << BRICK_SHIFT, n) - 1 - c
    elif s < 0:
        room = c - wp.max((b - r) << BRICK_SHIFT, 0)
    return wp.min(room, left)


@wp.func
def octant_base(step: wp.vec3i, shape: wp.vec3i) -> int:
    """Where the brick field (``warp_mas.bricks.forward_reach``, octant-major) of a walk moving
    by ``step`` starts: its octant (bit 4: z steps down, 2: y, 1: x) times the bricks per
    octant."""
    nb = wp.vec3i((shape[0] + BRICK - 1) >> BRICK_SHIFT, (shape[1] + BRICK - 1) >> BRICK_SHIFT,
                  (shape[2] + BRICK - 1) >> BRICK_SHIFT)
    octant = wp.where(step[0] < 0, 4, 0) + wp.where(step[1] < 0, 2, 0) + wp.where(step[2] < 0, 1, 0)
    return octant * nb[0] * nb[1] * nb[2]


@wp.func
def other_brick(was: wp.vec3i, cell: wp.vec3i) -> bool:
    """Whether a crossing from cell ``was`` to ``cell`` entered another brick."""
    return (was[0] >> BRICK_SHIFT) != (cell[0] >> BRICK_SHIFT) or (was[1] >> BRICK_SHIFT) != (cell[1] >> BRICK_SHIFT) \
        or (was[2] >> BRICK_SHIFT) != (cell[2] >> BRICK_SHIFT)


@wp.func
def jump_ahead(bricks: wp.array(dtype=wp.uint8), base: int, shape: wp.vec3i, p: wp.vec3, d: wp.vec3,
               step: wp.vec3i, cell: wp.vec3i, left: wp.vec3i, nxt: wp.vec3, t: float):
    """On entering a brick: if the field (from ``base``, ``octant_base``) says it is empty, take
    every crossing that stays inside the cube of empty bricks ahead of it at once (they cross
    nothing; ``walk.step_jump``), so that the next crossing leaves the cube. Returns
    ``(jumped, cell, left, next, t)``; unchanged when nothing was taken."""
    nb1 = (shape[1] + BRICK - 1) >> BRICK_SHIFT
    nb2 = (shape[2] + BRICK - 1) >> BRICK_SHIFT
    r = int(bricks[base + ((cell[0] >> BRICK_SHIFT) * nb1 + (cell[1] >> BRICK_SHIFT)) * nb2
                   + (cell[2] >> BRICK_SHIFT)]) - 1
    if r >= 0:
        room = wp.vec3i(region_room(cell[0], step[0], shape[0], left[0], r),
                        region_room(cell[1], step[1], shape[1], left[1], r),
                        region_room(cell[2], step[2], shape[2], left[2], r))
        if room[0] + room[1] + room[2] > 0:
            jc, jl, jn, jt = step_jump(p, d, step, cell, left, nxt, t, room)
            if jl[0] + jl[1] + jl[2] < left[0] + left[1] + left[2]:
                return int(1), jc, jl, jn, jt
    return int(0), cell, left, nxt, t


@wp.func
def optical_depth(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    p: wp.vec3,
    q: wp.vec3,
) -> wp.vec3:
    """Integral of the extinction along the straight segment from ``p`` to ``q``.

    Only the part of the segment inside ``[box_lo, box_hi)`` (the cells that hold any
    absorption) is walked (``walk.walk_begin``): outside it the extinction is zero. Inside,
    ``bricks`` holds, per octant of travel (``warp_mas.bricks.octant_signs``) and brick of
    ``BRICK**3`` cells, the side ``k`` of the empty cube of bricks that starts at the brick and
    reaches ahead (``warp_mas.bricks.forward_reach``; 0 where the brick absorbs): entering a
    brick with ``k >= 1``, the walk crosses that cube in one jump (``walk.step_jump``). The
    field is read only on entering a brick (a walk inside an absorbing brick does not look it up
    again at every cell: 1.11-1.16x; ``jump_ahead``). A piece of length 0 (the segment touches a
    cell at an edge or corner) adds nothing. The march carries only the walk and the additive
    ``tau``; nothing multiplies across iterations.
    """
    tau = wp.vec3(0.0)
    if box_hi[0] <= box_lo[0] or box_hi[1] <= box_lo[1] or box_hi[2] <= box_lo[2]:
        return tau
    d = q - p
    w = walk_begin(p, d, 1.0, box_lo, box_hi)
    if walk_misses(w):
        return tau
    stride0 = shape[1] * shape[2]
    stride1 = shape[2]
    # past this optical depth (in units of the segment parameter) exp(-tau) is 0 in float32
    # in every channel, so the rest of the walk cannot change the result
    opaque = DARK_DEPTH / wp.length(d)
    step = w.step
    base = octant_base(step, shape)
    cell = w.cell
    left = w.left
    nxt = w.next
    t = w.t
    going = int(1)
    entered = int(1)  # the walk has just entered a brick: look it up
    while going != 0:
        if tau[0] > opaque and tau[1] > opaque and tau[2] > opaque:
            return wp.vec3(OPAQUE_DEPTH)
        if entered != 0 and left[0] + left[1] + left[2] > 0:
            entered = 0
            jumped, cell, left, nxt, t = jump_ahead(bricks, base, shape, p, d, step, cell, left, nxt, t)
            if jumped != 0:
                continue
        axis = step_axis(left, nxt)
        t_next = step_end(nxt, axis, t, w.t_end)
        if t_next > t:  # a piece of length 0 (edge or corner contact) adds nothing
            tau += sigma[cell[0] * stride0 + cell[1] * stride1 + cell[2]] * (t_next - t)
        t = t_next
        if axis < 0:
            going = 0
        else:
            was = cell
            cell, left, nxt = step_cross(p, d, step, cell, left, nxt, axis)
            if other_brick(was, cell):
                entered = 1
    return tau * wp.length(d)


def brick_count(shape) -> int:
    """Number of bricks covering a ``(nz, ny, nx)`` grid."""
    return int(np.prod([-(-int(n) // BRICK_SIZE) for n in shape]))


@wp.kernel(enable_backward=False)
def mark_bricks(sigma: wp.array(dtype=wp.vec3), shape: wp.vec3i, bricks: wp.array(dtype=wp.uint8)):
    """``bricks[b] = 1`` for each brick that holds a cell with any extinction (``bricks`` starts
    at zeros; concurrent writes all store 1): the occupancy ``warp_mas.bricks.forward_reach``
    turns into the field the march reads (on a GPU; the CPU marks it in NumPy)."""
    z, y, x = wp.tid()
    e = sigma[(z * shape[1] + y) * shape[2] + x]
    if e[0] > 0.0 or e[1] > 0.0 or e[2] > 0.0:
        nb1 = (shape[1] + BRICK - 1) >> BRICK_SHIFT
        nb2 = (shape[2] + BRICK - 1) >> BRICK_SHIFT
        bricks[((z >> BRICK_SHIFT) * nb1 + (y >> BRICK_SHIFT)) * nb2 + (x >> BRICK_SHIFT)] = wp.uint8(1)


@wp.func
def hash_unit(x: int, salt: int) -> float:
    """A deterministic pseudo-random number in [0, 1) from an integer (PCG-style mix)."""
    h = wp.uint32(x) * wp.uint32(747796405) + wp.uint32(1013904223) + wp.uint32(salt) * wp.uint32(277803737)
    h = ((h >> ((h >> wp.uint32(28)) + wp.uint32(4))) ^ h) * wp.uint32(277803737)
    h = (h >> wp.uint32(22)) ^ h
    return float(h >> wp.uint32(8)) / 16777216.0


@wp.func
def sample_point(cell: wp.vec3i, cell_id: int, j: int, samples: int, jitter: wp.vec3) -> wp.vec3:
    """Sample ``j`` of ``samples`` inside ``cell``: its centre for one sample, else a rotated R2
    low-discrepancy set (stratified jitter) along the axes where ``jitter`` is 1."""
    if samples == 1:
        return wp.vec3(float(cell[0]) + 0.5, float(cell[1]) + 0.5, float(cell[2]) + 0.5)
    u0 = wp.mod(0.5 + float(j) * R2_A1 + hash_unit(cell_id, 1), 1.0)
    u1 = wp.mod(0.5 + float(j) * R2_A2 + hash_unit(cell_id, 2), 1.0)
    u2 = wp.mod(0.5 + float(j) * R2_A3 + hash_unit(cell_id, 3), 1.0)
    return wp.vec3(
        float(cell[0]) + 0.5 + (u0 - 0.5) * jitter[0],
        float(cell[1]) + 0.5 + (u1 - 0.5) * jitter[1],
        float(cell[2]) + 0.5 + (u2 - 0.5) * jitter[2],
    )


@wp.func
def cell_of(c: int, shape: wp.vec3i) -> wp.vec3i:
    return wp.vec3i(c / (shape[1] * shape[2]), (c / shape[2]) % shape[1], c % shape[2])


@wp.kernel(enable_backward=False)
def exact_gather(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    light_positions: wp.array(dtype=wp.vec3),
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    cell_ids: wp.array(dtype=wp.int32),
    samples: int,
    jitter: wp.vec3,
    records: wp.array2d(dtype=vec4d),
):
    """For launch index ``(l, k)``: the transmittance from light ``l`` to cell ``cell_ids[k]``,
    summed over its sub-cell samples, stored (not added) in the blackboard. Each entry is written
    once, so it is kept in floating point (``records.float_record``): no floor on deep shadows."""
    l, k = wp.tid()
    c = cell_ids[k]
    cell = cell_of(c, shape)
    p = light_positions[l]
    total = vec4d(wp.float64(0.0))
    for j in range(samples):
        tau = optical_depth(sigma, shape, box_lo, box_hi, bricks, p, sample_point(cell, c, j, samples, jitter))
        total += float_record(wp.vec3(wp.exp(-tau[0]), wp.exp(-tau[1]), wp.exp(-tau[2])))
    records[l, c] = total


@wp.kernel(enable_backward=False)
def exact_steps(
    shape: wp.vec3i,
    light_positions: wp.array(dtype=wp.vec3),
    cell_ids: wp.array(dtype=wp.int32),
    steps: wp.array2d(dtype=wp.int32),
):
    """Cells crossed by the centre segment of each (light, cell): the work of one sample."""
    l, k = wp.tid()
    cell = cell_of(cell_ids[k], shape)
    p = light_positions[l]
    c0 = wp.clamp(int(wp.floor(p[0])), 0, shape[0] - 1)
    c1 = wp.clamp(int(wp.floor(p[1])), 0, shape[1] - 1)
    c2 = wp.clamp(int(wp.floor(p[2])), 0, shape[2] - 1)
    steps[l, k] = wp.abs(cell[0] - c0) + wp.abs(cell[1] - c1) + wp.abs(cell[2] - c2) + 1
