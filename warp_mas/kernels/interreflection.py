"""Diffuse interreflection kernels: light from point lights and from Lambertian surface faces,
carried to surface faces and to cells with the exact transmittance of ``exact.optical_depth``.

A *surface face* is a face of an opaque cell whose neighbour is not opaque (per channel, a
``mask`` of 0/1). Each face carries one radiance ``L``, from the irradiance at its centre (the
reference discretisation), uniform over the face. What it gives a receiver is integrated over
the face exactly where the receiver is near (distance between centres below ``near``):

- 3D (``power = 2``): a receiving face point gets ``L`` times the face's projected solid angle
  (Lambert's polygon formula), a cell centre ``L`` times its solid angle (two Van Oosterom-
  Strackee triangles); far away these become ``L cos_s cos_r / r**2`` and ``L cos_s / r**2``;
- 2D flatland (``power = 1``): ``L |sin b - sin a|`` over the angles ``a, b`` the segment spans
  from the receiver's normal, and ``L`` times the angle it subtends; far away
  ``L cos_s cos_r / r`` and ``L cos_s / r``.

The transmittance of each pair is that of the segment between the two centres.

Every kernel *gathers*: one thread per receiver loops over every emitter and writes only its
own outputs (no atomics), so results do not depend on thread count or launch order. Segments
start and end a hair (``LIFT``) off the face, on its open side, so that the opaque cell behind
it never enters the optical depth.
"""

import warp as wp

from .exact import optical_depth

#: Distance of segment end points from the face they start or end on, in cells.
LIFT = wp.constant(1.0e-3)


@wp.func
def spread(r: float, power: int) -> float:
    """``1 / r**power``: 3D (``power = 2``) or flatland (``power = 1``) spreading."""
    if power == 1:
        return 1.0 / r
    return 1.0 / (r * r)


@wp.func
def tangents(n: wp.vec3):
    """Two unit vectors along the face whose normal is the axis vector ``n``."""
    if wp.abs(n[0]) > 0.5:
        return wp.vec3(0.0, 1.0, 0.0), wp.vec3(0.0, 0.0, 1.0)
    if wp.abs(n[1]) > 0.5:
        return wp.vec3(0.0, 0.0, 1.0), wp.vec3(1.0, 0.0, 0.0)
    return wp.vec3(1.0, 0.0, 0.0), wp.vec3(0.0, 1.0, 0.0)


@wp.func
def in_plane_tangent(n: wp.vec3) -> wp.vec3:
    """The tangent of a 2D (lifted, no z) face with normal ``n``."""
    if wp.abs(n[1]) > 0.5:
        return wp.vec3(0.0, 0.0, 1.0)
    return wp.vec3(0.0, 1.0, 0.0)


@wp.func
def edge_term(a: wp.vec3, b: wp.vec3, n: wp.vec3) -> float:
    """One edge of Lambert's formula: the angle ``a -> b`` times ``n . unit(a x b)``."""
    cr = wp.cross(a, b)
    lc = wp.length(cr)
    if lc <= 0.0:
        return 0.0
    angle = wp.atan2(lc, wp.dot(a, b))
    return angle * wp.dot(n, cr) / lc


@wp.func
def projected_solid_angle(x: wp.vec3, n_r: wp.vec3, c: wp.vec3, n_s: wp.vec3, power: int) -> float:
    """Integral of ``cos`` (to the normal ``n_r`` at ``x``) over the directions the unit face
    at ``c`` (normal ``n_s``) covers: the irradiance a radiance of 1 on it gives ``x``. The
    face lies wholly on the open side of ``x``'s plane (grid faces never straddle it)."""
    if power == 1:
        t = in_plane_tangent(n_s)
        t_r = in_plane_tangent(n_r)
        a = c - t * 0.5 - x
        b = c + t * 0.5 - x
        a = wp.vec3(0.0, a[1], a[2])
        b = wp.vec3(0.0, b[1], b[2])
        return wp.abs(wp.dot(b, t_r) / wp.length(b) - wp.dot(a, t_r) / wp.length(a))
    u, v = tangents(n_s)
    p0 = c - u * 0.5 - v * 0.5 - x
    p1 = c + u * 0.5 - v * 0.5 - x
    p2 = c + u * 0.5 + v * 0.5 - x
    p3 = c - u * 0.5 + v * 0.5 - x
    total = edge_term(p0, p1, n_r) + edge_term(p1, p2, n_r) + edge_term(p2, p3, n_r) + edge_term(p3, p0, n_r)
    return 0.5 * wp.abs(total)


@wp.func
def triangle_solid_angle(a: wp.vec3, b: wp.vec3, c: wp.vec3) -> float:
    """Solid angle of the triangle ``a, b, c`` (relative to the viewer), Van Oosterom-Strackee."""
    la = wp.length(a)
    lb = wp.length(b)
    lc = wp.length(c)
    num = wp.abs(wp.dot(a, wp.cross(b, c)))
    den = la * lb * lc + wp.dot(a, b) * lc + wp.dot(a, c) * lb + wp.dot(b, c) * la
    return 2.0 * wp.atan2(num, den)


@wp.func
def solid_angle(x: wp.vec3, c: wp.vec3, n_s: wp.vec3, power: int) -> float:
    """Solid angle (3D) or plane angle (flatland) the unit face at ``c`` subtends at ``x``."""
    if power == 1:
        t = in_plane_tangent(n_s)
        a = c - t * 0.5 - x
        b = c + t * 0.5 - x
        a = wp.vec3(0.0, a[1], a[2])
        b = wp.vec3(0.0, b[1], b[2])
        return wp.abs(wp.atan2(wp.length(wp.cross(a, b)), wp.dot(a, b)))
    u, v = tangents(n_s)
    p0 = c - u * 0.5 - v * 0.5 - x
    p1 = c + u * 0.5 - v * 0.5 - x
    p2 = c + u * 0.5 + v * 0.5 - x
    p3 = c - u * 0.5 + v * 0.5 - x
    return triangle_solid_angle(p0, p1, p2) + triangle_solid_angle(p0, p2, p3)


@wp.func
def transmittance(sigma: wp.array(dtype=wp.vec3), shape: wp.vec3i, box_lo: wp.vec3i, box_hi: wp.vec3i,
                  bricks: wp.array(dtype=wp.uint8), p: wp.vec3, q: wp.vec3) -> wp.vec3:
    tau = optical_depth(sigma, shape, box_lo, box_hi, bricks, p, q)
    return wp.vec3(wp.exp(-tau[0]), wp.exp(-tau[1]), wp.exp(-tau[2]))


@wp.func
def light_on_face(sigma: wp.array(dtype=wp.vec3), shape: wp.vec3i, box_lo: wp.vec3i, box_hi: wp.vec3i,
                  bricks: wp.array(dtype=wp.uint8), light: wp.vec3, radiance: wp.vec3, c: wp.vec3, n: wp.vec3,
                  mask: wp.vec3, power: int) -> wp.vec3:
    """A point light's irradiance ``I T cos / r**power`` on the face at ``c`` facing ``n``, with
    the transmittance to the point lifted ``LIFT`` off the face (0 behind the face). Shared by
    ``light_to_faces`` and its adjoint."""
    d = light - c
    r = wp.length(d)
    cos_r = wp.dot(n, d) / wp.max(r, 1.0e-12)
    if cos_r > 0.0:
        t = transmittance(sigma, shape, box_lo, box_hi, bricks, light, c + n * LIFT)
        return wp.cw_mul(wp.cw_mul(radiance, t), mask) * (cos_r * spread(r, power))
    return wp.vec3(0.0)


@wp.kernel(enable_backward=False)
def light_to_faces(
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
    irradiance: wp.array2d(dtype=wp.vec3),
):
    """Direct irradiance ``I T cos / r**power`` from light ``l`` on face ``f`` (launch ``(l, f)``)."""
    l, f = wp.tid()
    irradiance[l, f] = light_on_face(sigma, shape, box_lo, box_hi, bricks, light_positions[l], light_radiance[l],
                                     centres[f], normals[f], masks[f], power)


@wp.struct
class Emitters:
    """The face tree (``warp_mas.face_tree``) as device arrays, and how it is walked."""

    centre: wp.array(dtype=wp.vec3)
    anchor: wp.array(dtype=wp.vec3)
    normal: wp.array(dtype=wp.vec3)
    radius: wp.array(dtype=float)
    leaf: wp.array(dtype=wp.int32)
    skip: wp.array(dtype=wp.int32)
    #: ``(k, n_nodes)``: summed radiance of each node's faces, per stacked source
    power: wp.array2d(dtype=wp.vec3)
    #: a node is taken whole when ``theta * distance > radius``; 0 walks every face
    theta: float
    #: centre distance below which a face is integrated over its area
    near: float


@wp.func
def descend(em: Emitters, i: int, r: float) -> bool:
    """Whether the walk must open node ``i`` (an internal node too close to stand for its faces)."""
    return em.leaf[i] < 0 and em.theta * r <= em.radius[i]


@wp.kernel(enable_backward=False)
def faces_to_faces(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    em: Emitters,
    centres: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    masks: wp.array(dtype=wp.vec3),
    power: int,
    first: int,
    irradiance: wp.array2d(dtype=wp.vec3),
):
    """Irradiance on face ``first + g`` from every emitter (``em.power[k]`` for each of the
    ``k`` stacked light sources), overwriting ``irradiance[:, first + g]``."""
    g = wp.tid() + first
    cg = centres[g]
    ng = normals[g]
    mg = masks[g]
    n_stack = em.power.shape[0]
    for k in range(n_stack):
        irradiance[k, g] = wp.vec3(0.0)
    if mg[0] + mg[1] + mg[2] == 0.0:
        return
    qg = cg + ng * LIFT
    i = int(0)
    n_nodes = em.leaf.shape[0]
    while i < n_nodes:
        d = em.centre[i] - cg
        r = wp.length(d)
        if descend(em, i, r):
            i = i + 1
            continue
        if r > 0.0:
            ns = em.normal[i]
            cos_r = wp.dot(ng, d) / r
            cos_s = -wp.dot(ns, d) / r
            if cos_r > 0.0 and cos_s > 0.0:
                t = wp.cw_mul(transmittance(sigma, shape, box_lo, box_hi, bricks, em.anchor[i] + ns * LIFT, qg), mg)
                w = cos_r * cos_s * spread(r, power)
                if em.leaf[i] >= 0 and r < em.near:
                    w = projected_solid_angle(cg, ng, em.centre[i], ns, power)
                for k in range(n_stack):
                    irradiance[k, g] = irradiance[k, g] + wp.cw_mul(em.power[k, i], t) * w
        i = em.skip[i]


@wp.kernel(enable_backward=False)
def faces_to_cells(
    sigma: wp.array(dtype=wp.vec3),
    shape: wp.vec3i,
    box_lo: wp.vec3i,
    box_hi: wp.vec3i,
    bricks: wp.array(dtype=wp.uint8),
    em: Emitters,
    cell_ids: wp.array(dtype=wp.int32),
    cell_masks: wp.array(dtype=wp.vec3),
    power: int,
    first: int,
    fluence: wp.array2d(dtype=wp.vec3),
):
    """Fluence rate at the centre of cell ``cell_ids[first + i]`` from every emitter, times
    ``cell_masks`` (0 in the channels where the cell is opaque); overwrites
    ``fluence[:, first + i]``."""
    j = wp.tid() + first
    cid = cell_ids[j]
    nyx = shape[1] * shape[2]
    p = wp.vec3(float(cid / nyx) + 0.5, float((cid / shape[2]) % shape[1]) + 0.5, float(cid % shape[2]) + 0.5)
    m = cell_masks[j]
    n_stack = em.power.shape[0]
    for k in range(n_stack):
        fluence[k, j] = wp.vec3(0.0)
    i = int(0)
    n_nodes = em.leaf.shape[0]
    while i < n_nodes:
        d = p - em.centre[i]
        r = wp.length(d)
        if descend(em, i, r):
            i = i + 1
            continue
        ns = em.normal[i]
        cos_s = wp.dot(ns, d) / r
        if cos_s > 0.0:
            t = wp.cw_mul(transmittance(sigma, shape, box_lo, box_hi, bricks, em.anchor[i] + ns * LIFT, p), m)
            w = cos_s * spread(r, power)
            if em.leaf[i] >= 0 and r < em.near:
                w = solid_angle(p, em.centre[i], ns, power)
            for k in range(n_stack):
                fluence[k, j] = fluence[k, j] + wp.cw_mul(em.power[k, i], t) * w
        i = em.skip[i]
