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

The walk state is a ``Walk``: the current cell, the step and the crossings left per axis (the
walk cannot leave the box: an axis with none left never moves again), the parameter ``t`` at
which the current cell was entered, and each axis's next crossing.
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
def axis_next(w: Walk, i: int) -> float:
    """Parameter of axis ``i``'s next crossing; ``NEVER`` when it has none left."""
    if w.left[i] == 0:
        return NEVER
    return plane_crossing(w.p[i], w.d[i], w.cell[i], w.step[i], 0)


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
        w.next[i] = axis_next(w, i)
    return w


@wp.func
def walk_misses(w: Walk) -> bool:
    return w.t_end <= w.t


@wp.func
def walk_done(w: Walk) -> bool:
    """No crossing left: the current cell is the last one."""
    return w.left[0] + w.left[1] + w.left[2] == 0


@wp.func
def walk_axis(w: Walk) -> int:
    """The axis of the next crossing (the smallest parameter; ties go to the higher axis, and
    the tied crossing then follows at once with a piece of length 0); -1 when none is left."""
    if walk_done(w):
        return -1
    if w.next[0] < w.next[1] and w.next[0] < w.next[2]:
        return 0
    if w.next[1] < w.next[2]:
        return 1
    return 2


@wp.func
def piece_end(w: Walk, axis: int) -> float:
    """Where the current cell's piece ends: the next crossing (``axis``), or the walk's end,
    never before the piece's start nor after the walk's end."""
    if axis < 0:
        return w.t_end
    return wp.max(wp.min(w.next[axis], w.t_end), w.t)


@wp.func
def walk_cross(w: Walk, axis: int) -> Walk:
    """Cross into the next cell along ``axis``."""
    r = w
    r.t = piece_end(w, axis)
    r.cell[axis] = w.cell[axis] + w.step[axis]
    r.left[axis] = w.left[axis] - 1
    r.next[axis] = axis_next(r, axis)
    return r


@wp.func
def crossings_taken(w: Walk, i: int, room: int, t_exit: float) -> int:
    """How many of axis ``i``'s next ``room`` crossings come strictly before ``t_exit``: an
    estimate from the rate, then corrected against the crossings' own parameters."""
    if room == 0:
        return 0
    p = w.p[i]
    d = w.d[i]
    c = w.cell[i]
    s = w.step[i]
    k = room
    if t_exit < NEVER:
        k = int(wp.clamp(wp.ceil((t_exit - w.next[i]) * wp.abs(d)), 0.0, float(room)))
    while k < room and plane_crossing(p, d, c, s, k) < t_exit:
        k += 1
    while k > 0 and plane_crossing(p, d, c, s, k - 1) >= t_exit:
        k -= 1
    return k


@wp.func
def walk_jump(w: Walk, room: wp.vec3i) -> Walk:
    """Take at once every crossing that comes before the first one that would use more than
    ``room[i]`` crossings of some axis ``i`` (the crossings that keep the walk inside a region
    of cells, such as an empty brick). The walk is left in the last cell of that region."""
    r = w
    t_exit = float(NEVER)
    for i in range(3):
        if w.left[i] > room[i]:
            t_exit = wp.min(t_exit, plane_crossing(w.p[i], w.d[i], w.cell[i], w.step[i], room[i]))
    t_last = w.t
    for i in range(3):
        k = crossings_taken(w, i, room[i], t_exit)
        if k > 0:
            t_last = wp.max(t_last, plane_crossing(w.p[i], w.d[i], w.cell[i], w.step[i], k - 1))
            r.cell[i] = w.cell[i] + w.step[i] * k
            r.left[i] = w.left[i] - k
    for i in range(3):
        r.next[i] = axis_next(r, i)
    r.t = wp.min(t_last, w.t_end)
    return r
