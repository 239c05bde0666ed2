"""Bresenham ray casting (the paper's light propagation), one code path for 2D and 3D.

A 2D grid ``(ny, nx)`` runs as a 3D grid ``(1, ny, nx)``: with no motion along z the 3D
Bresenham below reduces exactly to the 2D algorithm.

The N-dimensional Bresenham used here needs no "major axis": with ``n = max_i |d_i|`` every axis
keeps an error term ``e_i = 2|d_i| - n``; at each step an axis moves when ``e_i > 0`` (then
``e_i -= 2n``) and ``e_i += 2|d_i|``. The major axis has ``e = n > 0`` and so moves every step;
for two axes this is the textbook algorithm (``D = 2dy - dx``; ``if D > 0: y += 1; D -= 2dx``;
``D += 2dy``). A ray visits ``n + 1`` cells, its start and end cells included.

The blackboard records are fixed-point integers (``warp_mas.kernels.records``), so that adding
and later subtracting a ray's contribution is exact, and sums do not depend on the order in
which rays arrive (deterministic on every device).
"""

import warp as wp

from .records import FIXED_SCALE, scaled_record, vec4l

@wp.func
def cell_index(p: wp.vec3i, shape: wp.vec3i) -> int:
    return (p[0] * shape[1] + p[1]) * shape[2] + p[2]


@wp.func
def ray_length(start: wp.vec3i, end: wp.vec3i) -> int:
    """Number of Bresenham steps from ``start`` to ``end`` (cells visited minus one)."""
    return wp.max(wp.max(wp.abs(end[0] - start[0]), wp.abs(end[1] - start[1])), wp.abs(end[2] - start[2]))


@wp.func
def bresenham_start(start: wp.vec3i, end: wp.vec3i):
    """Per-axis distances, directions, step count ``n`` and initial error terms of a ray."""
    d = wp.vec3i(wp.abs(end[0] - start[0]), wp.abs(end[1] - start[1]), wp.abs(end[2] - start[2]))
    s = wp.vec3i(wp.sign(end[0] - start[0]), wp.sign(end[1] - start[1]), wp.sign(end[2] - start[2]))
    n = wp.max(wp.max(d[0], d[1]), d[2])
    e = wp.vec3i(2 * d[0] - n, 2 * d[1] - n, 2 * d[2] - n)
    return d, s, n, e


@wp.func
def axis_strides(s: wp.vec3i, shape: wp.vec3i) -> wp.vec3i:
    """How far the linear cell index (``cell_index``) moves for one step along each axis."""
    return wp.vec3i(s[0] * shape[1] * shape[2], s[1] * shape[2], s[2])


@wp.func
def bresenham_advance(p: wp.vec3i, c: int, e: wp.vec3i, d: wp.vec3i, s: wp.vec3i, stride: wp.vec3i, n: int):
    """One step of the N-D Bresenham: the next cell, its linear index (``c`` moved by
    ``stride``, from ``axis_strides``) and the next error terms. Written out per axis (a loop
    over the axes and a recomputed ``cell_index`` cost the CPU deposit a fifth of its time), and
    branch-free: whether an axis moves is a select, since on a slanted ray it is as good as
    random to a branch predictor."""
    m = wp.vec3i(wp.where(e[0] > 0, 1, 0), wp.where(e[1] > 0, 1, 0), wp.where(e[2] > 0, 1, 0))
    q = p + wp.cw_mul(m, s)
    ci = c + m[0] * stride[0] + m[1] * stride[1] + m[2] * stride[2]
    f = e + 2 * d - (2 * n) * m
    return q, ci, f


@wp.func
def diagonal_slot(da: int, db: int) -> int:
    """0 where ``db == da``, 1 where ``db == -da``, -1 off both diagonals."""
    if db == da:
        return 0
    if db == -da:
        return 1
    return -1


@wp.func
def spill_index(p: wp.vec3i, home: wp.vec3i, split_axes: wp.vec3i, shape: wp.vec3i) -> int:
    """Where cell ``p`` goes in a spill row, or -1 for the records.

    A cell on a plane ``p_i == home_i`` of a flagged axis (``split_axes[i] >= 1``) spills, and
    so does, where two axes ``a < b`` are flagged with 2, a cell on their diagonals
    ``p_b - home_b == +-(p_a - home_a)``: those separate the rays by their major axis. A spill
    row holds the three planes (each in the raster order of its two other axes: ``ny*nx``, then
    ``nz*nx``, then ``nz*ny`` entries), then the two diagonals of the pairs (0, 1), (0, 2) and
    (1, 2) (indexed by the diagonal, ``p_a`` and the third axis: ``2*nz*nx``, ``2*nz*ny``,
    ``2*ny*nz``). A cell on several goes to the first (``warp_mas.orthants.spill_size``)."""
    n0 = shape[0]
    n1 = shape[1]
    n2 = shape[2]
    if split_axes[0] != 0 and p[0] == home[0]:
        return p[1] * n2 + p[2]
    if split_axes[1] != 0 and p[1] == home[1]:
        return n1 * n2 + p[0] * n2 + p[2]
    if split_axes[2] != 0 and p[2] == home[2]:
        return n1 * n2 + n0 * n2 + p[0] * n1 + p[1]
    base = n1 * n2 + n0 * n2 + n0 * n1
    d0 = p[0] - home[0]
    d1 = p[1] - home[1]
    d2 = p[2] - home[2]
    if split_axes[0] > 1 and split_axes[1] > 1:
        k = diagonal_slot(d0, d1)
        if k >= 0:
            return base + (k * n0 + p[0]) * n2 + p[2]
    base += 2 * n0 * n2
    if split_axes[0] > 1 and split_axes[2] > 1:
        k = diagonal_slot(d0, d2)
        if k >= 0:
            return base + (k * n0 + p[0]) * n1 + p[1]
    base += 2 * n0 * n1
    if split_axes[1] > 1 and split_axes[2] > 1:
        k = diagonal_slot(d1, d2)
        if k >= 0:
            return base + (k * n1 + p[1]) * n0 + p[0]
    return -1


@wp.func
def ray_done(k: int, n: int, t: wp.vec3) -> bool:
    """Whether the ray ends after step ``k``: its last cell, or every channel exactly 0 (``t >= 0``:
    the sum is 0 exactly when every channel is, and a sum of positive floats never rounds to
    0; fewer instructions than three tests)."""
    return k == n or t[0] + t[1] + t[2] == 0.0


@wp.func
def walk_axes(d: wp.vec3i, n: int):
    """The axes of a ray's linear-index walk: ``m``, the first major axis (``d_m == n``: it
    moves every step), and the two others ``a`` and ``b``, ordered so that ``b`` is one that
    never moves (``d_b == 0``) wherever ``a`` is not: a 2D ray, or a 3D ray in a plane of the
    grid, then needs one error term per step instead of two."""
    m = int(2)
    if d[0] == n:
        m = 0
    elif d[1] == n:
        m = 1
    a = (m + 1) % 3
    b = (m + 2) % 3
    if d[a] == 0:
        a = b
        b = (m + 1) % 3
    return m, a, b


@wp.func
def factor(a: wp.vec3) -> wp.vec3:
    """What one Bresenham step multiplies a ray by in a cell of absorption ``a``: ``1 - a``, in
    float32 (as NumPy's ``np.float32(1) - a``). Formed here, step by step, rather than read from
    a grid of its own: building that grid was a pass over every cell (5-7% of a ``propagate``
    on one CPU thread) and 12 more bytes per cell."""
    return wp.vec3(1.0, 1.0, 1.0) - a


@wp.func
def is_clear(f: wp.vec3) -> bool:
    """Whether a cell's factor ``f = 1 - a`` is exactly 1 in every channel (it leaves a ray as
    it is), for any ``f``. Three equalities: ``wp.min`` / ``wp.max`` keep NumPy's NaN rules,
    which cost a dozen more instructions per step (the plain deposit 1.05-1.14x slower)."""
    return f[0] == 1.0 and f[1] == 1.0 and f[2] == 1.0


@wp.func
def march(absorption: wp.array(dtype=wp.vec3), records: wp.array2d(dtype=vec4l), l: int, c: int, ea: int,
          eb: int, d: wp.vec3i, stride: wp.vec3i, n: int, k: int, stop: int, t: wp.vec3, scale: float,
          sign: wp.int64):
    """Go on with a ray from step ``k`` at cell ``c`` (``ea``, ``eb``: the error terms of its
    walk axes ``a``, ``b`` from ``walk_axes``; ``t``: its transmittance before that cell),
    every cell's record into ``records``, up to step ``stop`` (``n + 1``: to its end) or until
    the energy runs out. Returns ``(c, ea, eb, k, t)`` after the last cell written: the ray
    has ended where ``k > n`` or ``t`` is all 0 (``ray_ended``), and ``k`` is then the number
    of cells it wrote in all.

    The same steps as ``bresenham_advance``, on the linear cell index alone and per walk axis:
    the major axis moves without a test, and a minor axis moves by a branch-free select
    (``e > 0``), because on a slanted ray that test is as good as random and a mispredicted
    branch costs more than the select (1.15x in 3D to 1.3x in 2D faster than a branch per
    axis). A clear cell (``is_clear``) leaves ``t``, and so the record, as they are: the
    multiply, the conversion to fixed point and the end-of-energy test are skipped there (same
    records; another 1.02-1.12x)."""
    m, a, b = walk_axes(d, n)
    sm = stride[m]
    sa = stride[a]
    sb = stride[b]
    da2 = 2 * d[a]
    db2 = 2 * d[b]
    n2 = 2 * n
    record = scaled_record(t, scale, sign)
    end = stop  # cut short where the energy runs out
    while k < end:
        f = factor(absorption[c])
        if not is_clear(f):
            t = wp.cw_mul(t, f)
            record = scaled_record(t, scale, sign)
            if t[0] + t[1] + t[2] == 0.0:  # t >= 0: every channel is 0 (as in ray_done)
                end = k + 1
        wp.atomic_add(records, l, c, record)
        k += 1
        ma = wp.where(ea > 0, 1, 0)
        c += sm + ma * sa
        ea += da2 - ma * n2
        if db2 != 0:  # a second minor axis moves (not on a 2D ray or a ray in a grid plane)
            mb = wp.where(eb > 0, 1, 0)
            c += mb * sb
            eb += db2 - mb * n2
    return c, ea, eb, k, t


@wp.func
def ray_ended(k: int, n: int, t: wp.vec3) -> bool:
    """Whether a ray that ``march`` returned at step ``k`` has ended: past its last cell, or out
    of energy (every channel 0; ``t >= 0``)."""
    return k > n or t[0] + t[1] + t[2] == 0.0


@wp.func
def cast_start(absorption: wp.array(dtype=wp.vec3), shape: wp.vec3i, home: wp.vec3i, d: wp.vec3i, s: wp.vec3i,
               n: int, e: wp.vec3i, stride: wp.vec3i, split_axes: wp.vec3i, records: wp.array2d(dtype=vec4l),
               spill: wp.array2d(dtype=vec4l), l: int, scale: float, sign: wp.int64):
    """The start of a ray from the light cell ``home``: with an axis flagged in ``split_axes``,
    every cell tested against the light's planes (and diagonals) and written to ``spill`` where
    it lies on one (``spill_index``), for as long as the ray may still meet one. Returns
    ``(c, e, k, t, steps)``: the state for ``march`` to go on from (cell ``c`` at step ``k``,
    error terms ``e``, transmittance ``t``), and ``steps`` the cells written if the ray ended
    here, else -1. With no axis flagged nothing is written (``spill`` is not read): ``k = 0``.

    Once a ray is on no flagged plane or diagonal, the rest of it is the plain march, unless it
    can meet one again. It cannot meet a plane again: it moves one way along each axis. Nor
    a diagonal of a pair that holds its major axis ``m``: ``|p_m - L_m|`` grows by one every
    step and the other axis's distance by at most one, so once smaller it stays smaller. Only
    the diagonal of the two other axes (3D, that pair flagged 2) can come back, and then every
    cell is tested to the end. (Every 2D split thus leaves the test early: the diagonal split
    cost 2.3x the plain cast when it tested every cell.)"""
    m, a, b = walk_axes(d, n)
    may_return = split_axes[a] > 1 and split_axes[b] > 1
    spilling = split_axes[0] != 0 or split_axes[1] != 0 or split_axes[2] != 0
    p = home
    c = cell_index(p, shape)
    t = wp.vec3(1.0, 1.0, 1.0)
    k = int(0)
    steps = int(-1)
    while spilling:  # while a cell may spill
        t = wp.cw_mul(t, factor(absorption[c]))
        record = scaled_record(t, scale, sign)
        slot = spill_index(p, home, split_axes, shape)
        if slot >= 0:
            wp.atomic_add(spill, l, slot, record)
        else:
            wp.atomic_add(records, l, c, record)
        if ray_done(k, n, t):
            steps = k + 1
            break
        k += 1
        p, c, e = bresenham_advance(p, c, e, d, s, stride, n)
        if slot < 0 and not may_return:
            break
    return c, e, k, t, steps


@wp.kernel(enable_backward=False)
def bresenham_deposit(
    absorption: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    light_cells: wp.array(dtype=wp.vec3i),
    ray_ends: wp.array(dtype=wp.vec3i),
    ray_ids: wp.array(dtype=wp.int32),
    sign: wp.int64,
    split_axes: wp.vec3i,
    records: wp.array2d(dtype=vec4l),
    spill: wp.array2d(dtype=vec4l),
    ray_steps: wp.array2d(dtype=wp.int32),
):
    """Cast ray ``ray_ids[r]`` of light ``l`` for every launch index ``(l, r)``: one ray per
    thread, the GPU's deposit (the CPU's is ``bresenham_deposit_strips``, same records).

    Every visited cell multiplies the ray's transmittance by its own ``1 - a`` and then writes
    the modulated ray to the blackboard (``sign`` = +1 adds it, -1 takes it back out). The ray
    ends at its boundary cell, or as soon as every channel is exactly zero.
    ``ray_steps[l, ray_ids[r]]`` receives the number of cells the ray wrote (the work count,
    without a pass over the blackboard).

    With an axis flagged in ``split_axes`` (one group of rays on a CPU thread), a cell that lies
    on the light cell's plane across a flagged axis (or, flagged 2, on a diagonal:
    ``spill_index``) writes to ``spill`` instead of ``records`` (``cast_start``). Rays that end
    on different sides of those planes then share no other cell, so CPU threads can cast them
    at once (``warp_mas.orthants``). With no axis flagged the whole ray is the plain ``march``.
    """
    l, r = wp.tid()
    home = light_cells[l]
    ray = ray_ids[r]
    d, s, n, e = bresenham_start(home, ray_ends[ray])
    stride = axis_strides(s, shape)
    scale = float(sign) * FIXED_SCALE
    c, e, k, t, steps = cast_start(absorption, shape, home, d, s, n, e, stride, split_axes, records, spill, l,
                                   scale, sign)
    if steps < 0:
        m, a, b = walk_axes(d, n)
        c, ea, eb, k, t = march(absorption, records, l, c, e[a], e[b], d, stride, n, k, n + 1, t, scale, sign)
        steps = k
    ray_steps[l, ray] = steps


#: Rays per launch index of ``bresenham_deposit_strips``, and the steps each of them takes per
#: turn (measured on the 2D 512^2 and 1024^2 rooms: 16-32 steps give 1.3-1.45x the one-ray
#: deposit; 8 steps 1.2x, 64 steps 1.2-1.4x; in 3D 128^3, whose rays are short, it is even).
STRIP_RAYS = 256
STRIP_STEPS = wp.constant(32)


@wp.kernel(enable_backward=False)
def bresenham_deposit_strips(
    absorption: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    light_cells: wp.array(dtype=wp.vec3i),
    ray_ends: wp.array(dtype=wp.vec3i),
    ray_ids: wp.array(dtype=wp.int32),
    sign: wp.int64,
    split_axes: wp.vec3i,
    group: int,
    records: wp.array2d(dtype=vec4l),
    spill: wp.array2d(dtype=vec4l),
    ray_steps: wp.array2d(dtype=wp.int32),
    walk: wp.array2d(dtype=wp.vec4i),
    energy: wp.array2d(dtype=wp.vec3),
):
    """``bresenham_deposit`` of the rays ``ray_ids[g * group:(g + 1) * group]`` of light ``l``
    for every launch index ``(l, g)``, strip-mined for a CPU: every ray of the group takes
    ``STRIP_STEPS`` steps, one ray after the other, then every ray the next ``STRIP_STEPS``,
    and so on. Neighbouring rays cross nearly the same cells at the same step, so a ray finds
    the records and factors the one before it just used in the L1 cache; cast whole, one after
    the other, a ray of a few hundred steps has pushed them out by then (its records and
    factors are 1-2 cache lines a step). The sums are integers, so the order of the deposits
    does not matter: the records are the same, bit for bit.

    ``walk[l, r]`` (``c, ea, eb, k``) and ``energy[l, r]`` (``t``) hold ray ``ray_ids[r]``'s
    state between its turns (``k = -1``: ended); they need no initial value. Correct on any
    device (each launch index keeps to its own rays' state), but it pays only where a launch's
    indices run one after the other: a GPU runs ``bresenham_deposit``."""
    l, g = wp.tid()
    home = light_cells[l]
    scale = float(sign) * FIXED_SCALE
    r0 = g * group
    r1 = wp.min(r0 + group, ray_ids.shape[0])
    for r in range(r0, r1):
        ray = ray_ids[r]
        d, s, n, e = bresenham_start(home, ray_ends[ray])
        stride = axis_strides(s, shape)
        c, e, k, t, steps = cast_start(absorption, shape, home, d, s, n, e, stride, split_axes, records, spill,
                                       l, scale, sign)
        m, a, b = walk_axes(d, n)
        if steps >= 0:
            ray_steps[l, ray] = steps
            k = -1
        walk[l, r] = wp.vec4i(c, e[a], e[b], k)
        energy[l, r] = t
    turn_end = int(0)
    going = int(1)
    while going != 0:
        going = int(0)
        turn_end += STRIP_STEPS
        for r in range(r0, r1):
            state = walk[l, r]
            if state[3] >= 0:
                ray = ray_ids[r]
                d, s, n, e = bresenham_start(home, ray_ends[ray])
                stride = axis_strides(s, shape)
                c, ea, eb, k, t = march(absorption, records, l, state[0], state[1], state[2], d, stride, n,
                                        state[3], wp.min(turn_end, n + 1), energy[l, r], scale, sign)
                if ray_ended(k, n, t):
                    ray_steps[l, ray] = k
                    k = -1
                else:
                    going = int(1)
                walk[l, r] = wp.vec4i(c, ea, eb, k)
                energy[l, r] = t


@wp.kernel(enable_backward=False)
def bresenham_steps(
    light_cells: wp.array(dtype=wp.vec3i),
    ray_ends: wp.array(dtype=wp.vec3i),
    ray_ids: wp.array(dtype=wp.int32),
    steps: wp.array2d(dtype=wp.int32),
):
    """Upper bound of the cells each ray visits (its full length, before any early stop)."""
    l, r = wp.tid()
    steps[l, r] = ray_length(light_cells[l], ray_ends[ray_ids[r]]) + 1
