"""Hand-written adjoints of the light propagation (see ``docs/gradients.md``).

Warp's automatic adjoints are silently wrong through the dynamic, state-carrying loops of the
ray kernels (``docs/warp-notes.md``), so every kernel here is written by hand, launched with
``enable_backward=False`` next to the forward kernels of ``bresenham``, ``exact`` and
``shading``, and writes gradients only with ``+=`` / atomic adds.

Notation, per light ``l`` and cell ``c`` (all per RGB channel):

* ``H[l, c] = w * G[c] + P[l, c]``: the cotangent of ``per_light[l, c]``, from the cotangent ``G``
  of the combined shading (weight ``w`` = ``1/L`` for ``mean``, 1 for ``sum``) and an optional
  per-light cotangent ``P``.
* ``g[l, c] = H * radiance_l * falloff_l(c) / count[l, c]``: the cotangent of one value recorded
  on the blackboard (one Bresenham deposit, or one exact sub-cell sample).

Bresenham (``bresenham_adjoint``): a ray through cells ``c_0 .. c_m`` deposits
``t_j = prod_{i <= j} (1 - a_i)``, so ``dL/da_k = -(sum_{j >= k} g_j t_j) / (1 - a_k)``. The ray is
walked twice: pass 1 adds up the total ``S = sum_j g_j t_j`` (float64), pass 2 keeps the running
prefix ``P_k`` and adds ``-(S - P_k) / (1 - a_k)``. A channel with ``a_k == 1`` (the ray's value in
that channel is 0 from there on) instead gets ``-sum_{j >= k} g_j t_{k-1} prod_{k < i <= j} (1 - a_i)``
(the same expression without the division), tracked as a separate product; cells after the
first opaque cell of a channel get 0 in that channel. Where the ray stopped because every channel
reached 0, the traversal (where it ends, and so the counts) is held fixed: the one-sided
derivative of the deposits the ray made.

Exact (``exact_adjoint``): ``T = exp(-tau)``, ``tau = sum_k sigma_k l_k``, so
``dL/dsigma_k = -sum g T l_k`` over the segments through ``k``, and ``dsigma/da = 1/(1 - a)``
(0 for opaque cells). The light position moves the segment start ``p`` and with it every cell
boundary crossing ``s_b = (v - p_i) / d_i`` (``d = q - p``); with ``u = d/|d|``,
``dtau/dp = -u tau/|d| + |d| sum_b (sigma_before_b - sigma_after_b) (s_b - 1)/d_{i_b} e_{i_b}``.
"""

from typing import Any

import warp as wp

from .bresenham import axis_strides, bresenham_advance, bresenham_start, cell_index
from .records import mean_transmittance, record_count, record_sum, vec4d, vec4l
from .exact import cell_of, optical_depth, sample_point
from .walk import step_axis, step_cross, step_end, walk_begin, walk_misses
from .shading import MIN_DISTANCE, falloff_factor

#: Extinction that stands for an opaque cell (``warp_mas.device_scene.OPAQUE_EXTINCTION``).
OPAQUE_SIGMA = wp.constant(1.0e30)


# -- scene arrays from a device absorption grid -------------------------------------------------


@wp.func
def extinction_value(a: float) -> float:
    """``-ln(1 - a)`` computed in float64 (a series below 1e-4, where ``1 - a`` loses digits)."""
    x = wp.float64(a)
    if x >= wp.float64(1.0):
        return OPAQUE_SIGMA
    s = wp.float64(0.0)
    if x < wp.float64(1.0e-4):
        s = x + x * x * wp.float64(0.5) + x * x * x / wp.float64(3.0) + x * x * x * x * wp.float64(0.25)
    else:
        s = -wp.log(wp.float64(1.0) - x)
    return float(wp.min(s, wp.float64(1.0e30)))


@wp.kernel(enable_backward=False)
def materials(
    absorption: wp.array(dtype=wp.vec3),
    transmission: wp.array(dtype=wp.vec3),
    extinction: wp.array(dtype=wp.vec3),
):
    """Per cell: ``1 - a`` (float32, as the NumPy side computes it) and ``-ln(1 - a)``."""
    c = wp.tid()
    a = absorption[c]
    transmission[c] = wp.vec3(1.0 - a[0], 1.0 - a[1], 1.0 - a[2])
    extinction[c] = wp.vec3(extinction_value(a[0]), extinction_value(a[1]), extinction_value(a[2]))


@wp.kernel(enable_backward=False)
def absorbing_box(
    absorption: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    chunk: int,
    bounds: wp.array(dtype=wp.int32),
):
    """Min (``bounds[0:3]``) and max (``bounds[3:6]``) cell index of the cells with any ``a > 0``.

    ``bounds`` must start as ``(big, big, big, -1, -1, -1)``.
    """
    b = wp.tid()
    n = absorption.shape[0]
    lo = wp.vec3i(2147483647, 2147483647, 2147483647)
    hi = wp.vec3i(-1, -1, -1)
    start = b * chunk
    stop = wp.min(start + chunk, n)
    for c in range(start, stop):
        a = absorption[c]
        if a[0] > 0.0 or a[1] > 0.0 or a[2] > 0.0:
            p = cell_of(c, shape)
            lo = wp.vec3i(wp.min(lo[0], p[0]), wp.min(lo[1], p[1]), wp.min(lo[2], p[2]))
            hi = wp.vec3i(wp.max(hi[0], p[0]), wp.max(hi[1], p[1]), wp.max(hi[2], p[2]))
    if hi[0] >= 0:
        for i in range(3):
            wp.atomic_min(bounds, i, lo[i])
            wp.atomic_max(bounds, 3 + i, hi[i])


@wp.kernel(enable_backward=False)
def radiance_of(
    intensity: wp.array(dtype=float),
    color: wp.array(dtype=wp.vec3),
    radiance: wp.array(dtype=wp.vec3),
):
    l = wp.tid()
    radiance[l] = color[l] * intensity[l]


@wp.kernel(enable_backward=False)
def radiance_param_grad(
    radiance_grad: wp.array(dtype=wp.vec3),
    intensity: wp.array(dtype=float),
    color: wp.array(dtype=wp.vec3),
    want_intensity: int,
    want_color: int,
    intensity_grad: wp.array(dtype=float),
    color_grad: wp.array(dtype=wp.vec3),
):
    """``radiance = intensity * color``: chain the radiance gradient to both (added)."""
    l = wp.tid()
    rg = radiance_grad[l]
    if want_intensity != 0:
        intensity_grad[l] = intensity_grad[l] + wp.dot(rg, color[l])
    if want_color != 0:
        color_grad[l] = color_grad[l] + rg * intensity[l]


# -- shading ---------------------------------------------------------------------------------


@wp.func
def falloff_gradient(code: int, p: wp.vec3d, q: wp.vec3d) -> wp.vec3d:
    """Derivative of ``falloff_factor(code, p, q)`` with respect to the light position ``p``."""
    zero = wp.vec3d(wp.float64(0.0))
    if code == 0:
        return zero
    d = q - p
    r = wp.length(d)
    if r < wp.float64(MIN_DISTANCE):
        return zero
    if code == 1:
        return d / (r * r * r)
    return d * (wp.float64(2.0) / (r * r * r * r))


@wp.kernel(enable_backward=False)
def shade_adjoint(
    records: wp.array2d(dtype=Any),
    shape: wp.vec3i,
    light_positions: wp.array(dtype=wp.vec3d),
    light_radiance: wp.array(dtype=wp.vec3),
    light_falloff: wp.array(dtype=wp.int32),
    combine_weight: float,
    shading_grad: wp.array(dtype=wp.vec3),
    per_light_grad: wp.array2d(dtype=wp.vec3),
    has_per_light: int,
    chunk: int,
    b0: int,
    value_grad: wp.array2d(dtype=wp.vec3),
    radiance_grad: wp.array(dtype=wp.vec3),
    position_grad: wp.array(dtype=wp.vec3),
):
    """Adjoint of ``shading.shade`` for launch index ``(l, i)``: cells ``[b*chunk, (b+1)*chunk)``
    of block ``b = b0 + i`` (CPU threads take slices of the blocks).

    Writes ``value_grad[l, c]`` (the cotangent ``g`` of one recorded transmittance) and adds the
    gradients of the light's radiance and (falloff term) position. float64 inside, as ``shade``.
    """
    l, i = wp.tid()
    b = b0 + i
    n = shading_grad.shape[0]
    start = b * chunk
    stop = wp.min(start + chunk, n)
    p = light_positions[l]
    rad = wp.vec3d(light_radiance[l])
    code = light_falloff[l]
    weight = wp.float64(combine_weight)
    half = wp.float64(0.5)
    rg = wp.vec3d(wp.float64(0.0))
    pg = wp.vec3d(wp.float64(0.0))
    for c in range(start, stop):
        h = wp.vec3d(shading_grad[c]) * weight
        if has_per_light != 0:
            h = h + wp.vec3d(per_light_grad[l, c])
        count = record_count(records[l, c])
        if count == 0:
            value_grad[l, c] = wp.vec3(0.0)
            continue
        cell = cell_of(c, shape)
        centre = wp.vec3d(wp.float64(cell[0]) + half, wp.float64(cell[1]) + half, wp.float64(cell[2]) + half)
        f = falloff_factor(code, p, centre)
        t = mean_transmittance(records[l, c])
        value_grad[l, c] = wp.vec3(wp.cw_mul(h, rad) * (f / wp.float64(count)))
        ht = wp.cw_mul(h, t)
        rg += ht * f
        if code != 0:
            pg += falloff_gradient(code, p, centre) * wp.dot(ht, rad)
    wp.atomic_add(radiance_grad, l, wp.vec3(rg))
    wp.atomic_add(position_grad, l, wp.vec3(pg))


# -- Bresenham -------------------------------------------------------------------------------


@wp.func
def channel_vec(ch: int, v: float) -> wp.vec3:
    r = wp.vec3(0.0)
    r[ch] = v
    return r


@wp.kernel(enable_backward=False)
def bresenham_adjoint(
    transmission: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    light_cells: wp.array(dtype=wp.vec3i),
    ray_ends: wp.array(dtype=wp.vec3i),
    ray_ids: wp.array(dtype=wp.int32),
    value_grad: wp.array2d(dtype=wp.vec3),
    absorption_grad: wp.array(dtype=wp.vec3),
):
    """Adjoint of ``bresenham.bresenham_deposit`` for launch index ``(l, r)`` (adds into
    ``absorption_grad``). Replays the traversal of the forward, including its early stop."""
    l, r = wp.tid()
    p = light_cells[l]
    d, s, n, e_start = bresenham_start(p, ray_ends[ray_ids[r]])

    # pass 1: S = sum_j g_j t_j along the ray, in float64
    q = p
    e = e_start
    t = wp.vec3(1.0, 1.0, 1.0)
    total = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    active = int(0)
    stride = axis_strides(s, shape)
    c = cell_index(q, shape)
    for _step in range(n + 1):
        t = wp.cw_mul(t, transmission[c])
        gc = value_grad[l, c]
        if gc[0] != 0.0 or gc[1] != 0.0 or gc[2] != 0.0:
            active = 1
        total += wp.vec3d(wp.float64(gc[0]) * wp.float64(t[0]), wp.float64(gc[1]) * wp.float64(t[1]),
                          wp.float64(gc[2]) * wp.float64(t[2]))
        if t[0] == 0.0 and t[1] == 0.0 and t[2] == 0.0:
            break
        q, c, e = bresenham_advance(q, c, e, d, s, stride, n)
    if active == 0:
        return

    # pass 2: replay with the running prefix; opaque channels take the division-free branch
    q = p
    e = e_start
    t = wp.vec3(1.0, 1.0, 1.0)
    prefix = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    bypass = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    bypass_sum = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    opaque_cell = wp.vec3i(-1, -1, -1)
    c = cell_index(q, shape)
    for _step in range(n + 1):
        tr = transmission[c]
        gc = value_grad[l, c]
        t_prev = t
        t = wp.cw_mul(t_prev, tr)
        grad = wp.vec3(0.0)
        for ch in range(3):
            if opaque_cell[ch] < 0:
                if tr[ch] == 0.0:
                    opaque_cell[ch] = c
                    bypass[ch] = wp.float64(t_prev[ch])
                    bypass_sum[ch] = wp.float64(gc[ch]) * bypass[ch]
                else:
                    grad[ch] = float(-(total[ch] - prefix[ch]) / wp.float64(tr[ch]))
                    prefix[ch] = prefix[ch] + wp.float64(gc[ch]) * wp.float64(t[ch])
            else:
                bypass[ch] = bypass[ch] * wp.float64(tr[ch])
                bypass_sum[ch] = bypass_sum[ch] + wp.float64(gc[ch]) * bypass[ch]
        wp.atomic_add(absorption_grad, c, grad)
        if t[0] == 0.0 and t[1] == 0.0 and t[2] == 0.0:
            break
        q, c, e = bresenham_advance(q, c, e, d, s, stride, n)
    for ch in range(3):
        if opaque_cell[ch] >= 0:
            wp.atomic_add(absorption_grad, opaque_cell[ch], channel_vec(ch, float(-bypass_sum[ch])))


# -- exact -----------------------------------------------------------------------------------


@wp.func
def scatter_segment(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    p: wp.vec3,
    q: wp.vec3,
    w: wp.vec3,
    want_position: int,
    sigma_grad: wp.array(dtype=wp.vec3),
) -> wp.vec3:
    """Walk the segment ``p -> q`` inside ``[box_lo, box_hi)`` with the walk of
    ``exact.optical_depth`` (``walk.walk_begin`` / ``step_cross``), add ``w * l_k``
    (``w = dL/dtau``) to ``sigma_grad`` of every cell crossed with ``l_k > 0``, and return
    ``dL/dp = w . dtau/dp`` (when ``want_position``; zero otherwise)."""
    zero = wp.vec3(0.0)
    if box_hi[0] <= box_lo[0] or box_hi[1] <= box_lo[1] or box_hi[2] <= box_lo[2]:
        return zero
    d = q - p
    length = wp.length(d)
    if length == 0.0:
        return zero
    walk = walk_begin(p, d, 1.0, box_lo, box_hi)
    if walk_misses(walk):
        return zero
    stride0 = shape[1] * shape[2]
    stride1 = shape[2]
    cell = walk.cell
    left = walk.left
    nxt = walk.next
    t = walk.t
    cur = sigma[cell[0] * stride0 + cell[1] * stride1 + cell[2]]
    tau = wp.vec3(0.0)
    acc = wp.vec3(0.0)  # sum over crossings of (w . delta sigma) (s_b - 1) / d_i  e_i
    if want_position != 0 and walk.entry_axis >= 0:
        acc[walk.entry_axis] = acc[walk.entry_axis] + wp.dot(w, -cur) * (walk.t - 1.0) / d[walk.entry_axis]
    going = int(1)
    while going != 0:
        idx = cell[0] * stride0 + cell[1] * stride1 + cell[2]
        axis = step_axis(left, nxt)
        tc = step_end(nxt, axis, t, walk.t_end)
        seg = (tc - t) * length
        if seg > 0.0:
            wp.atomic_add(sigma_grad, idx, w * seg)
            tau += cur * seg
        t = tc
        if axis < 0:
            going = 0
        else:
            cell, left, nxt = step_cross(p, d, walk.step, cell, left, nxt, axis)
            nxt_sigma = sigma[cell[0] * stride0 + cell[1] * stride1 + cell[2]]
            if want_position != 0:
                acc[axis] = acc[axis] + wp.dot(w, cur - nxt_sigma) * (tc - 1.0) / d[axis]
            cur = nxt_sigma
    if want_position == 0:
        return zero
    if walk.exit_axis >= 0:
        acc[walk.exit_axis] = acc[walk.exit_axis] + wp.dot(w, cur) * (walk.t_end - 1.0) / d[walk.exit_axis]
    return d * (-wp.dot(w, tau) / (length * length)) + acc * length


@wp.kernel(enable_backward=False)
def exact_adjoint(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    light_positions: wp.array(dtype=wp.vec3),
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    grad_lo: wp.vec3i,
    grad_hi: wp.vec3i,
    cell_ids: wp.array(dtype=wp.int32),
    samples: int,
    jitter: wp.vec3,
    records: wp.array2d(dtype=vec4d),
    value_grad: wp.array2d(dtype=wp.vec3),
    want_position: int,
    sigma_grad: wp.array(dtype=wp.vec3),
    position_grad: wp.array2d(dtype=wp.vec3),
):
    """Adjoint of ``exact.exact_gather`` for launch index ``(l, k)``.

    ``[box_lo, box_hi)`` is the absorbing box the forward walked; ``[grad_lo, grad_hi)`` (which
    holds it) is where absorption gradients are wanted: every cell there that a segment crosses
    gets ``-g T l`` added to ``sigma_grad``. ``position_grad[l, k]`` gets the optical-depth part
    of the light-position gradient (when ``want_position``).
    """
    l, k = wp.tid()
    c = cell_ids[k]
    gl = value_grad[l, c]
    if gl[0] == 0.0 and gl[1] == 0.0 and gl[2] == 0.0:
        return
    cell = cell_of(c, shape)
    p = light_positions[l]
    pg = wp.vec3(0.0)
    for j in range(samples):
        q = sample_point(cell, c, j, samples, jitter)
        tr = wp.vec3(0.0)
        if samples == 1:
            tr = wp.vec3(record_sum(records[l, c]))
        else:
            tau = optical_depth(sigma, shape, box_lo, box_hi, bricks, p, q)
            tr = wp.vec3(wp.exp(-tau[0]), wp.exp(-tau[1]), wp.exp(-tau[2]))
        w = -wp.cw_mul(gl, tr)
        if w[0] == 0.0 and w[1] == 0.0 and w[2] == 0.0:
            continue
        pg += scatter_segment(sigma, shape, grad_lo, grad_hi, p, q, w, want_position, sigma_grad)
    if want_position != 0:
        position_grad[l, k] = position_grad[l, k] + pg


@wp.kernel(enable_backward=False)
def accumulate_absorption_grad(
    raw: wp.array(dtype=wp.vec3),
    transmission: wp.array(dtype=wp.vec3),
    from_sigma: int,
    absorption_grad: wp.array(dtype=wp.vec3),
):
    """``absorption_grad += raw`` (Bresenham) or ``+= raw / (1 - a)`` (exact, from
    ``dL/dsigma``; 0 for an opaque channel)."""
    c = wp.tid()
    g = raw[c]
    if from_sigma != 0:
        tr = transmission[c]
        out = wp.vec3(0.0)
        for ch in range(3):
            if tr[ch] > 0.0:
                out[ch] = g[ch] / tr[ch]
        g = out
    absorption_grad[c] = absorption_grad[c] + g


# -- inverse design --------------------------------------------------------------------------


@wp.kernel(enable_backward=False)
def masked_squared_error(
    shading: wp.array(dtype=wp.vec3),
    target: wp.array(dtype=wp.vec3),
    weight: wp.array(dtype=float),
    loss: wp.array(dtype=wp.float64),
    shading_grad: wp.array(dtype=wp.vec3),
):
    """``loss += sum_c weight_c |shading_c - target_c|^2`` and its cotangent (overwritten)."""
    c = wp.tid()
    r = shading[c] - target[c]
    wc = weight[c]
    shading_grad[c] = r * (2.0 * wc)
    if wc != 0.0:
        wp.atomic_add(loss, 0, wp.float64(wc * wp.dot(r, r)))


#: Logits are kept in [-15, 15] so that ``sigmoid`` stays strictly inside (0, 1) in float32.
LOGIT_LIMIT = wp.constant(15.0)


@wp.func
def sigmoid(x: float) -> float:
    if x >= 0.0:
        return 1.0 / (1.0 + wp.exp(-x))
    e = wp.exp(x)
    return e / (1.0 + e)


@wp.kernel(enable_backward=False)
def adam_logits(
    design_cells: wp.array(dtype=wp.int32),
    absorption_grad: wp.array(dtype=wp.vec3),
    lr: float,
    beta1: float,
    beta2: float,
    eps: float,
    bias1: float,
    bias2: float,
    logits: wp.array(dtype=wp.vec3),
    m: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    absorption: wp.array(dtype=wp.vec3),
):
    """One Adam step on the logits of the design cells (``a = sigmoid(logit)``), then write the
    new absorption of those cells. ``bias1 = 1 - beta1**t``, ``bias2 = 1 - beta2**t``."""
    i = wp.tid()
    c = design_cells[i]
    th = logits[i]
    ga = absorption_grad[c]
    mi = m[i]
    vi = v[i]
    new_th = wp.vec3(0.0)
    new_m = wp.vec3(0.0)
    new_v = wp.vec3(0.0)
    new_a = wp.vec3(0.0)
    for ch in range(3):
        a = sigmoid(th[ch])
        g = ga[ch] * a * (1.0 - a)
        mm = beta1 * mi[ch] + (1.0 - beta1) * g
        vv = beta2 * vi[ch] + (1.0 - beta2) * g * g
        x = wp.clamp(th[ch] - lr * (mm / bias1) / (wp.sqrt(vv / bias2) + eps), -LOGIT_LIMIT, LOGIT_LIMIT)
        new_m[ch] = mm
        new_v[ch] = vv
        new_th[ch] = x
        new_a[ch] = sigmoid(x)
    logits[i] = new_th
    m[i] = new_m
    v[i] = new_v
    absorption[c] = new_a


# Both record formats instantiated at import, so that no launch (from several CPU threads at
# once, warp_mas.threads) creates an overload of a generic kernel.
for _records in (vec4l, vec4d):
    wp.overload(shade_adjoint, {"records": wp.array2d(dtype=_records)})
