"""Exact-length traversal (Amanatides-Woo): Beer-Lambert along the segment light -> sample.

For every cell and light, one segment per sub-cell sample runs from the light position to the
sample point (the cell centre when there is one sample). The segment is walked cell by cell; in
each cell the exact length ``l`` of the segment inside it multiplies that cell's extinction
``sigma = -ln(1 - a)`` (opaque cells carry ``OPAQUE_EXTINCTION``, finite so that a segment
of zero length through one adds 0, not NaN). The march returns only the additive optical depth ``tau`` (no state is
multiplied across iterations), and ``exp(-tau)`` is applied after it, which keeps the loop
differentiable (see WARP_NOTES.md) and makes the transmittance ``prod (1 - a) ** l`` exact.

A 2D grid runs as ``(1, ny, nx)`` with every point at ``z = 0.5``: no segment moves along z.
"""

import warp as wp

from .records import to_record, vec4l

#: Golden-ratio based R2 sequence constants (Roberts 2018) for stratified sub-cell samples.
R2_A1 = wp.constant(0.7548776662466927)
R2_A2 = wp.constant(0.5698402909980532)
R2_A3 = wp.constant(0.4301597090019468)

#: Optical depth beyond which ``exp(-tau)`` rounds to 0 in float32 (exp(-104) < 1.4e-45).
DARK_DEPTH = wp.constant(104.0)
#: What a walk that stopped early in the dark returns: large enough that ``exp(-tau)`` is 0.
OPAQUE_DEPTH = wp.constant(1.0e30)

#: The crossing "time" of an axis that has no crossing left.
NEVER = wp.constant(1.0e30)


@wp.func
def axis_step(p: float, d: float, cell: int):
    """Per axis: (step, t of the first boundary crossing, t between crossings)."""
    if d > 0.0:
        return 1, (float(cell + 1) - p) / d, 1.0 / d
    if d < 0.0:
        return -1, (float(cell) - p) / d, -1.0 / d
    return 0, 1.0e30, 1.0e30


@wp.func
def clip_to_box(p: wp.vec3, d: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> wp.vec2:
    """The part ``[t0, t1]`` of ``p + t d``, ``t`` in [0, 1], inside the box ``[lo, hi]``
    (``t0 > t1`` when the segment misses it)."""
    t0 = float(0.0)
    t1 = float(1.0)
    for i in range(3):
        if d[i] != 0.0:
            a = (lo[i] - p[i]) / d[i]
            b = (hi[i] - p[i]) / d[i]
            t0 = wp.max(t0, wp.min(a, b))
            t1 = wp.min(t1, wp.max(a, b))
        elif p[i] < lo[i] or p[i] > hi[i]:
            t0 = 2.0
    return wp.vec2(t0, t1)


@wp.func
def optical_depth(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    p: wp.vec3,
    q: wp.vec3,
) -> wp.vec3:
    """Integral of the extinction along the straight segment from ``p`` to ``q``.

    Only the part of the segment inside ``[box_lo, box_hi)`` (the cells that hold any
    absorption) is walked: outside it the extinction is zero. Each axis steps exactly the
    number of cell boundaries between the first and last cell, so the walk cannot leave the box.
    The march carries only index state and the additive ``tau``; nothing multiplies across
    iterations.
    """
    tau = wp.vec3(0.0)
    if box_hi[0] <= box_lo[0] or box_hi[1] <= box_lo[1] or box_hi[2] <= box_lo[2]:
        return tau
    d = q - p
    span = clip_to_box(p, d, wp.vec3(float(box_lo[0]), float(box_lo[1]), float(box_lo[2])),
                       wp.vec3(float(box_hi[0]), float(box_hi[1]), float(box_hi[2])))
    if span[0] >= span[1]:
        return tau
    a = p + d * span[0]
    b = p + d * span[1]
    c0 = wp.clamp(int(wp.floor(a[0])), box_lo[0], box_hi[0] - 1)
    c1 = wp.clamp(int(wp.floor(a[1])), box_lo[1], box_hi[1] - 1)
    c2 = wp.clamp(int(wp.floor(a[2])), box_lo[2], box_hi[2] - 1)
    e0 = wp.clamp(int(wp.floor(b[0])), box_lo[0], box_hi[0] - 1)
    e1 = wp.clamp(int(wp.floor(b[1])), box_lo[1], box_hi[1] - 1)
    e2 = wp.clamp(int(wp.floor(b[2])), box_lo[2], box_hi[2] - 1)
    s0, tm0, td0 = axis_step(p[0], d[0], c0)
    s1, tm1, td1 = axis_step(p[1], d[1], c1)
    s2, tm2, td2 = axis_step(p[2], d[2], c2)
    stride0 = shape[1] * shape[2]
    stride1 = shape[2]
    idx = c0 * stride0 + c1 * stride1 + c2
    # crossings left per axis; an axis with none left never moves again, so rounding at a
    # corner cannot walk the segment out of [start cell, end cell]
    r0 = wp.abs(e0 - c0)
    r1 = wp.abs(e1 - c1)
    r2 = wp.abs(e2 - c2)
    if r0 == 0:
        tm0 = NEVER
    if r1 == 0:
        tm1 = NEVER
    if r2 == 0:
        tm2 = NEVER
    t = span[0]
    # past this optical depth (in units of the segment parameter) exp(-tau) is 0 in float32
    # in every channel, so the rest of the walk cannot change the result
    opaque = DARK_DEPTH / wp.length(d)
    for _i in range(r0 + r1 + r2):
        if tau[0] > opaque and tau[1] > opaque and tau[2] > opaque:
            return wp.vec3(OPAQUE_DEPTH)
        if tm0 < tm1 and tm0 < tm2:
            tau += sigma[idx] * wp.max(tm0 - t, 0.0)
            t = tm0
            idx += s0 * stride0
            r0 -= 1
            tm0 += td0
            if r0 == 0:
                tm0 = NEVER
        elif tm1 < tm2:
            tau += sigma[idx] * wp.max(tm1 - t, 0.0)
            t = tm1
            idx += s1 * stride1
            r1 -= 1
            tm1 += td1
            if r1 == 0:
                tm1 = NEVER
        else:
            tau += sigma[idx] * wp.max(tm2 - t, 0.0)
            t = tm2
            idx += s2
            r2 -= 1
            tm2 += td2
            if r2 == 0:
                tm2 = NEVER
    tau += sigma[idx] * wp.max(span[1] - t, 0.0)
    return tau * wp.length(d)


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
    cell_ids: wp.array(dtype=wp.int32),
    samples: int,
    jitter: wp.vec3,
    records: wp.array2d(dtype=vec4l),
):
    """For launch index ``(l, k)``: the transmittance from light ``l`` to cell ``cell_ids[k]``,
    summed over its sub-cell samples, stored (not added) in the blackboard."""
    l, k = wp.tid()
    c = cell_ids[k]
    cell = cell_of(c, shape)
    p = light_positions[l]
    total = vec4l(wp.int64(0))
    for j in range(samples):
        tau = optical_depth(sigma, shape, box_lo, box_hi, p, sample_point(cell, c, j, samples, jitter))
        total += to_record(wp.vec3(wp.exp(-tau[0]), wp.exp(-tau[1]), wp.exp(-tau[2])))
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
