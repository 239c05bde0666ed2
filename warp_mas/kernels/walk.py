"""The one cell walk (Amanatides-Woo) of every exact-length traversal.

The exact march (``exact.optical_depth``), its adjoint (``adjoints.scatter_segment``), the camera
view (``warp_mas.render.view``) and the incremental propagator's segment-box tests
(``affected.segment_meets_boxes``) all clip with ``clip_segment`` and the first three walk with
the functions below, so a fix here fixes all of them.

Crossings come from the plane index, not from an accumulated sum: the parameter of the next
crossing along axis ``i`` is ``(plane - p_i) / d_i``, one correctly rounded division of exact
operands for lattice-aligned input. Two crossings that coincide (the segment passes through a
cell edge or corner) therefore get the same float, and the piece between them has length
exactly 0: a segment that only touches a cell contributes nothing there, whatever the start of
the walk. (``t += dt`` drifts by an ulp per step, which let a walk enter an opaque cell for
3.8e-7 of a cell and black out the light.) Pieces are clamped to the clipped span and never
negative.

``walk_begin`` clips and sets up a ``Walk``: the first cell, the step and the crossings left per
axis (the walk cannot leave the box: an axis with none left never moves again), the parameter
``t`` of the first cell's entry and ``t_end`` of the walk's end, and each axis's next crossing.
The loop then carries ``(cell, left, next, t)`` as plain vectors and advances them with
``step_axis`` / ``step_end`` / ``step_cross`` (and ``step_jump`` across empty regions): carrying
the struct itself through the loop made the march three times slower on the CPU (copies).

A walk, in full::

    w = walk_begin(p, d, t_max, lo, hi)
    if not walk_misses(w):
        cell, left, nxt, t = w.cell, w.left, w.next, w.t
        while True:
            axis = step_axis(left, nxt)
            t_next = step_end(nxt, axis, t, w.t_end)
            ...  # the piece [t, t_next] in cell (length 0 at an edge or corner contact)
            t = t_next
            if axis < 0: break
            cell, left, nxt = step_cross(p, d, w.step, cell, left, nxt, axis)
"""

import warp as wp

#: The crossing parameter of an axis that has no crossing left.
NEVER = wp.constant(1.0e30)


@wp.struct
class Walk:
    cell: wp.vec3i
    step: wp.vec3i
    left: wp.vec3i
    p: wp.vec3
    d: wp.vec3
    t: float
    t_end: float
    next: wp.vec3
    entry_axis: int
    exit_axis: int


@wp.func
def clip_segment(p: wp.vec3, d: wp.vec3, t_max: float, lo: wp.vec3, hi: wp.vec3):
    """The part ``[t0, t1]`` of ``p + t d``, ``t`` in ``[0, t_max]``, inside the closed box
    ``[lo, hi]`` (``t0 > t1`` when it misses), and the axes of the entry and exit faces (-1 where
    the segment starts / ends inside the box)."""
    t0 = float(0.0)
    t1 = float(t_max)
    ax0 = int(-1)
    ax1 = int(-1)
    for i in range(3):
        if d[i] != 0.0:
            a = (lo[i] - p[i]) / d[i]
            b = (hi[i] - p[i]) / d[i]
            near = wp.min(a, b)
            far = wp.max(a, b)
            if near > t0:
                t0 = near
                ax0 = i
            if far < t1:
                t1 = far
                ax1 = i
        elif p[i] < lo[i] or p[i] > hi[i]:
            t0 = 2.0 * NEVER
    return wp.vec2(t0, t1), ax0, ax1


@wp.func
def cell_in_box(x: wp.vec3, lo: wp.vec3i, hi: wp.vec3i) -> wp.vec3i:
    """The cell holding point ``x``, clamped to the cells ``[lo, hi)``."""
    return wp.vec3i(wp.clamp(int(wp.floor(x[0])), lo[0], hi[0] - 1), wp.clamp(int(wp.floor(x[1])), lo[1], hi[1] - 1),
                    wp.clamp(int(wp.floor(x[2])), lo[2], hi[2] - 1))


@wp.func
def plane_crossing(p: float, d: float, cell: int, s: int, k: int) -> float:
    """Parameter of the ``k``-th (0-based) plane crossed after leaving ``cell`` by steps ``s``:
    the plane's index over ``d``, never an accumulated sum."""
    plane = cell + s * k
    if s > 0:
        plane = plane + 1
    return (float(plane) - p) / d


@wp.func
def walk_begin(p: wp.vec3, d: wp.vec3, t_max: float, lo: wp.vec3i, hi: wp.vec3i) -> Walk:
    """The walk of ``p + t d``, ``t`` in ``[0, t_max]``, through the cells ``[lo, hi)`` (a box
    that holds at least one cell). ``walk_misses`` tells whether there is anything to walk."""
    w = Walk()
    w.p = p
    w.d = d
    span, ax0, ax1 = clip_segment(p, d, t_max, wp.vec3(float(lo[0]), float(lo[1]), float(lo[2])),
                                  wp.vec3(float(hi[0]), float(hi[1]), float(hi[2])))
    w.entry_axis = ax0
    w.exit_axis = ax1
    w.t = span[0]
    w.t_end = span[1]
    w.step = wp.vec3i(0)
    w.left = wp.vec3i(0)
    w.next = wp.vec3(NEVER)
    if span[0] >= span[1]:
        w.cell = lo
        w.t_end = w.t
        return w
    w.cell = cell_in_box(p + d * span[0], lo, hi)
    end = cell_in_box(p + d * span[1], lo, hi)
    for i in range(3):
        if d[i] > 0.0:
            w.step[i] = 1
        elif d[i] < 0.0:
            w.step[i] = -1
        # an axis whose start and end cells agree never moves, whatever its rounding says
        w.left[i] = wp.abs(end[i] - w.cell[i])
        if w.left[i] > 0 and w.step[i] == 0:
            w.left[i] = 0
    for i in range(3):
        if w.left[i] > 0:
            w.next[i] = plane_crossing(p[i], d[i], w.cell[i], w.step[i], 0)
    return w


@wp.func
def walk_misses(w: Walk) -> bool:
    return w.t_end <= w.t


@wp.func
def crossings_taken(p: float, d: float, c: int, s: int, nxt: float, room: int, t_exit: float) -> int:
    """How many of an axis's next ``room`` crossings (the first at ``nxt``) come strictly before
    ``t_exit``: an estimate from the rate, corrected against the crossings' own parameters."""
    if room == 0:
        return 0
    k = room
    if t_exit < NEVER:
        k = int(wp.clamp(wp.ceil((t_exit - nxt) * wp.abs(d)), 0.0, float(room)))
    while k < room and plane_crossing(p, d, c, s, k) < t_exit:
        k += 1
    while k > 0 and plane_crossing(p, d, c, s, k - 1) >= t_exit:
        k -= 1
    return k


@wp.func
def step_jump(p: wp.vec3, d: wp.vec3, step: wp.vec3i, cell: wp.vec3i, left: wp.vec3i, nxt: wp.vec3, t: float,
              room: wp.vec3i):
    """Take at once every crossing before the first one that would need more than ``room[i]``
    crossings of some axis ``i`` (those that keep the walk in a region of cells, such as an empty
    brick): the new ``(cell, left, next, t)``, in the last cell of that region."""
    t_exit = float(NEVER)
    for i in range(3):
        if left[i] > room[i]:
            t_exit = wp.min(t_exit, plane_crossing(p[i], d[i], cell[i], step[i], room[i]))
    c = cell
    l = left
    n = nxt
    t_last = t
    for i in range(3):
        k = crossings_taken(p[i], d[i], cell[i], step[i], nxt[i], room[i], t_exit)
        if k > 0:
            t_last = wp.max(t_last, plane_crossing(p[i], d[i], cell[i], step[i], k - 1))
            c[i] = cell[i] + step[i] * k
            l[i] = left[i] - k
            n[i] = NEVER
            if l[i] > 0:
                n[i] = plane_crossing(p[i], d[i], c[i], step[i], 0)
    return c, l, n, t_last


@wp.func
def step_axis(left: wp.vec3i, nxt: wp.vec3) -> int:
    """The axis of the next crossing (smallest parameter; ties go to the higher axis, and the
    tied crossing then follows at once with a piece of length 0); -1 when none is left."""
    if left[0] + left[1] + left[2] == 0:
        return -1
    if nxt[0] < nxt[1] and nxt[0] < nxt[2]:
        return 0
    if nxt[1] < nxt[2]:
        return 1
    return 2


@wp.func
def step_end(nxt: wp.vec3, axis: int, t: float, t_end: float) -> float:
    """Where the current piece ends: the crossing on ``axis`` (or the walk's end when
    ``axis < 0``), clamped to ``[t, t_end]``."""
    e = t_end
    if axis == 0:
        e = nxt[0]
    elif axis == 1:
        e = nxt[1]
    elif axis == 2:
        e = nxt[2]
    return wp.max(wp.min(e, t_end), t)


@wp.func
def step_cross(p: wp.vec3, d: wp.vec3, step: wp.vec3i, cell: wp.vec3i, left: wp.vec3i, nxt: wp.vec3, axis: int):
    """Cross into the next cell along ``axis``: the new ``(cell, left, next)``, the crossed
    axis's next crossing from its plane index."""
    c = cell
    l = left
    n = nxt
    if axis == 0:
        c[0] = c[0] + step[0]
        l[0] = l[0] - 1
        n[0] = NEVER
        if l[0] > 0:
            n[0] = plane_crossing(p[0], d[0], c[0], step[0], 0)
    elif axis == 1:
        c[1] = c[1] + step[1]
        l[1] = l[1] - 1
        n[1] = NEVER
        if l[1] > 0:
            n[1] = plane_crossing(p[1], d[1], c[1], step[1], 0)
    else:
        c[2] = c[2] + step[2]
        l[2] = l[2] - 1
        n[2] = NEVER
        if l[2] > 0:
            n[2] = plane_crossing(p[2], d[2], c[2], step[2], 0)
    return c, l, n

