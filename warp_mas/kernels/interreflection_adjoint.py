"""Hand-written adjoints of the interreflection transports (every face on its own, theta 0).

Each transport adds, per (emitter, receiver) pair, ``c = P * w * T`` with ``T = exp(-tau)``
and ``tau`` the optical depth of the segment. Its adjoint, for a receiver cotangent ``g``:

- the emitter's radiance gets ``g * w * T`` (what the backward pass carries to the bounce
  before), gathered by one thread per emitter over every receiver (no atomics);
- each cell the segment crosses gets ``-g * c * l`` on its extinction (``l``: the length of the
  segment in the cell), deposited by re-walking the segment (``deposit_depth``), with atomic
  adds (a GPU runs many emitters at once; the CPU runs one thread).

The geometry ``w`` is the forward kernels' own (``kernels.interreflection``), so forward and
adjoint agree pair by pair.
"""

import warp as wp

from .walk import step_axis, step_cross, step_end, walk_begin, walk_misses
from .interreflection import LIFT, light_on_face, projected_solid_angle, solid_angle, spread, transmittance


@wp.func
def deposit_depth(grad_sigma: wp.array(dtype=wp.vec3), shape: wp.vec3i, p: wp.vec3, q: wp.vec3, coef: wp.vec3):
    """``grad_sigma[cell] += coef * l(cell)`` for every cell the segment ``p -> q`` crosses with
    ``l > 0`` (the exact march's walk, ``kernels.walk``)."""
    d = q - p
    w = walk_begin(p, d, 1.0, wp.vec3i(0, 0, 0), shape)
    if walk_misses(w):
        return
    length = wp.length(d)
    cell = w.cell
    left = w.left
    nxt = w.next
    t = w.t
    going = int(1)
    while going != 0:
        axis = step_axis(left, nxt)
        t_next = step_end(nxt, axis, t, w.t_end)
        if t_next > t:
            wp.atomic_add(grad_sigma, (cell[0] * shape[1] + cell[1]) * shape[2] + cell[2], coef * ((t_next - t) * length))
        t = t_next
        if axis < 0:
            going = 0
        else:
            cell, left, nxt = step_cross(p, d, w.step, cell, left, nxt, axis)


@wp.kernel(enable_backward=False)
def light_to_faces_adjoint(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    light_positions: wp.array(dtype=wp.vec3),
    light_radiance: wp.array(dtype=wp.vec3),
    centres: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    masks: wp.array(dtype=wp.vec3),
    power: int,
    grad_irradiance: wp.array2d(dtype=wp.vec3),
    grad_sigma: wp.array(dtype=wp.vec3),
):
    """Extinction gradient of ``sum(grad_irradiance * light_to_faces)`` (launch ``(l, f)``)."""
    l, f = wp.tid()
    c = centres[f]
    n = normals[f]
    if wp.dot(n, light_positions[l] - c) > 0.0:  # the face sees the light (else its value is 0)
        value = light_on_face(sigma, shape, box_lo, box_hi, bricks, light_positions[l], light_radiance[l], c, n,
                              masks[f], power)
        coef = -wp.cw_mul(grad_irradiance[l, f], value)
        deposit_depth(grad_sigma, shape, light_positions[l], c + n * LIFT, coef)


@wp.kernel(enable_backward=False)
def faces_to_faces_adjoint(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    centres: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    masks: wp.array(dtype=wp.vec3),
    radiance: wp.array2d(dtype=wp.vec3),
    grad_irradiance: wp.array2d(dtype=wp.vec3),
    power: int,
    near: float,
    grad_radiance: wp.array2d(dtype=wp.vec3),
    grad_sigma: wp.array(dtype=wp.vec3),
):
    """Per emitter face ``s`` (launch ``F``): ``grad_radiance[k, s]`` (overwritten) and the
    extinction gradient of ``sum(grad_irradiance * faces_to_faces(radiance))``."""
    s = wp.tid()
    cs = centres[s]
    ns = normals[s]
    n_stack = radiance.shape[0]
    for k in range(n_stack):
        grad_radiance[k, s] = wp.vec3(0.0)
    ps = cs + ns * LIFT
    for g in range(centres.shape[0]):
        cg = centres[g]
        ng = normals[g]
        mg = masks[g]
        d = cs - cg
        r = wp.length(d)
        if r > 0.0 and mg[0] + mg[1] + mg[2] > 0.0:
            cos_r = wp.dot(ng, d) / r
            cos_s = -wp.dot(ns, d) / r
            if cos_r > 0.0 and cos_s > 0.0:
                qg = cg + ng * LIFT
                t = wp.cw_mul(transmittance(sigma, shape, box_lo, box_hi, bricks, ps, qg), mg)
                w = cos_r * cos_s * spread(r, power)
                if r < near:
                    w = projected_solid_angle(cg, ng, cs, ns, power)
                coef = wp.vec3(0.0)
                for k in range(n_stack):
                    gk = grad_irradiance[k, g]
                    grad_radiance[k, s] = grad_radiance[k, s] + wp.cw_mul(gk, t) * w
                    coef = coef - wp.cw_mul(wp.cw_mul(gk, radiance[k, s]), t) * w
                deposit_depth(grad_sigma, shape, ps, qg, coef)


@wp.kernel(enable_backward=False)
def faces_to_cells_adjoint(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    centres: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    radiance: wp.array2d(dtype=wp.vec3),
    cell_ids: wp.array(dtype=wp.int32),
    cell_masks: wp.array(dtype=wp.vec3),
    grad_fluence: wp.array2d(dtype=wp.vec3),
    power: int,
    near: float,
    grad_radiance: wp.array2d(dtype=wp.vec3),
    grad_sigma: wp.array(dtype=wp.vec3),
):
    """Per emitter face ``s``: ``grad_radiance[k, s]`` (overwritten) and the extinction
    gradient of ``sum(grad_fluence * faces_to_cells(radiance))`` (``grad_fluence[k, i]`` for
    cell ``cell_ids[i]``)."""
    s = wp.tid()
    cs = centres[s]
    ns = normals[s]
    n_stack = radiance.shape[0]
    for k in range(n_stack):
        grad_radiance[k, s] = wp.vec3(0.0)
    ps = cs + ns * LIFT
    nyx = shape[1] * shape[2]
    for i in range(cell_ids.shape[0]):
        cid = cell_ids[i]
        p = wp.vec3(float(cid / nyx) + 0.5, float((cid / shape[2]) % shape[1]) + 0.5, float(cid % shape[2]) + 0.5)
        d = p - cs
        r = wp.length(d)
        cos_s = wp.dot(ns, d) / r
        if cos_s > 0.0:
            t = wp.cw_mul(transmittance(sigma, shape, box_lo, box_hi, bricks, ps, p), cell_masks[i])
            w = cos_s * spread(r, power)
            if r < near:
                w = solid_angle(p, cs, ns, power)
            coef = wp.vec3(0.0)
            for k in range(n_stack):
                gk = grad_fluence[k, i]
                grad_radiance[k, s] = grad_radiance[k, s] + wp.cw_mul(gk, t) * w
                coef = coef - wp.cw_mul(wp.cw_mul(gk, radiance[k, s]), t) * w
            deposit_depth(grad_sigma, shape, ps, p, coef)
