"""Exact-length traversal (Amanatides-Woo): Beer-Lambert along the segment light -> sample.

For every cell and light, one segment per sub-cell sample runs from the light position to the
sample point (the cell centre when there is one sample). The segment is walked cell by cell; in
each cell the exact length ``l`` of the segment inside it multiplies that cell's extinction
``sigma = -ln(1 - a)``. The march returns only the additive optical depth ``tau`` (no state is
multiplied across iterations), and ``exp(-tau)`` is applied after it, which keeps the loop
differentiable (see WARP_NOTES.md) and makes the transmittance ``prod (1 - a) ** l`` exact.

A 2D grid runs as ``(1, ny, nx)`` with every point at ``z = 0.5``: no segment moves along z.
"""

import warp as wp

from .bresenham import to_fixed

#: Golden-ratio based R2 sequence constants (Roberts 2018) for stratified sub-cell samples.
R2_A1 = wp.constant(0.7548776662466927)
R2_A2 = wp.constant(0.5698402909980532)
R2_A3 = wp.constant(0.4301597090019468)


@wp.func
def axis_step(p: float, d: float, cell: int):
    """Per axis: (step, t of the first boundary crossing, t between crossings)."""
    if d > 0.0:
        return 1, (float(cell + 1) - p) / d, 1.0 / d
    if d < 0.0:
        return -1, (float(cell) - p) / d, -1.0 / d
    return 0, 1.0e30, 1.0e30


@wp.func
def optical_depth(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    p: wp.vec3,
    q: wp.vec3,
) -> wp.vec3:
    """Integral of the extinction along the straight segment from ``p`` to ``q``.

    Each axis steps exactly ``|end_i - start_i|`` times, so the walk always ends in the cell of
    ``q`` even when floating-point ties put a crossing on a cell corner.
    """
    d = q - p
    length = wp.length(d)
    c0 = wp.clamp(int(wp.floor(p[0])), 0, shape[0] - 1)
    c1 = wp.clamp(int(wp.floor(p[1])), 0, shape[1] - 1)
    c2 = wp.clamp(int(wp.floor(p[2])), 0, shape[2] - 1)
    e0 = wp.clamp(int(wp.floor(q[0])), 0, shape[0] - 1)
    e1 = wp.clamp(int(wp.floor(q[1])), 0, shape[1] - 1)
    e2 = wp.clamp(int(wp.floor(q[2])), 0, shape[2] - 1)
    s0, tm0, td0 = axis_step(p[0], d[0], c0)
    s1, tm1, td1 = axis_step(p[1], d[1], c1)
    s2, tm2, td2 = axis_step(p[2], d[2], c2)
    n = wp.abs(e0 - c0) + wp.abs(e1 - c1) + wp.abs(e2 - c2)
    tau = wp.vec3(0.0)
    t = float(0.0)
    for _i in range(n):
        # advance the axis with the nearest crossing among those that still have to move
        m0 = tm0
        if c0 == e0:
            m0 = 2.0e30
        m1 = tm1
        if c1 == e1:
            m1 = 2.0e30
        m2 = tm2
        if c2 == e2:
            m2 = 2.0e30
        t_next = wp.min(wp.min(m0, m1), m2)
        t_next = wp.clamp(t_next, t, 1.0)
        seg = (t_next - t) * length
        if seg > 0.0:
            tau += sigma[(c0 * shape[1] + c1) * shape[2] + c2] * seg
        t = t_next
        if m0 <= m1 and m0 <= m2:
            c0 += s0
            tm0 += td0
        elif m1 <= m2:
            c1 += s1
            tm1 += td1
        else:
            c2 += s2
            tm2 += td2
    seg = (1.0 - t) * length
    if seg > 0.0:
        tau += sigma[(c0 * shape[1] + c1) * shape[2] + c2] * seg
    return tau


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
    cell_ids: wp.array(dtype=wp.int32),
    samples: int,
    jitter: wp.vec3,
    transmittance_sum: wp.array2d(dtype=wp.vec3l),
    ray_count: wp.array2d(dtype=wp.int32),
):
    """For launch index ``(l, k)``: the transmittance from light ``l`` to cell ``cell_ids[k]``,
    summed over its sub-cell samples, stored (not added) in the blackboard."""
    l, k = wp.tid()
    c = cell_ids[k]
    cell = cell_of(c, shape)
    p = light_positions[l]
    total = wp.vec3l(wp.int64(0), wp.int64(0), wp.int64(0))
    for j in range(samples):
        tau = optical_depth(sigma, shape, p, sample_point(cell, c, j, samples, jitter))
        total += to_fixed(wp.vec3(wp.exp(-tau[0]), wp.exp(-tau[1]), wp.exp(-tau[2])))
    transmittance_sum[l, c] = total
    ray_count[l, c] = samples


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
