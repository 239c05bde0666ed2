"""Diffuse interreflection: lit surfaces become light agents for the next bounce.

The paper's future work #2. Opaque cells reflect a fraction ``albedo`` of the light that reaches
their open faces, diffusely (Lambertian). Each *surface face* (a face between a cell that is
opaque in a channel and a neighbour that is not, see :func:`surface_faces`) carries one radiance,
``L = albedo * E / pi``, from the irradiance ``E`` at its centre; each face then lights every
other face and every non-opaque cell as a small Lambertian emitter at its centre, with the
exact transmittance of the segment between them (``kernels.interreflection``).

For ``N`` bounces: ``E_0`` is the direct irradiance on the faces, ``E_k = K L_k`` with
``L_k = albedo E_{k-1} / pi`` (``K``: face-to-face transport), faces report
``E_0 + ... + E_N`` and cells add the fluence rate of ``L_1 + ... + L_N``.

Units. 3D needs ``falloff="inverse_square"`` (a point light gives ``I T / r**2``). 2D is
*flatland*: light spreads over circles, so it needs ``falloff="inverse"`` (``I T / r``),
radiance is per unit length, a Lambertian face reflects ``L = albedo * E / 2`` (the cosine
integrates to 2 over a half circle) and a face of length 1 gives ``L cos / r``. Other falloffs
have no physical reflection and are refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral

import numpy as np
import warp as wp

from .device_scene import DeviceScene, extinction_of, make_bricks
from .face_tree import build_face_tree
from .rays import volume_shape
from .kernels import interreflection as ki

#: Centre distance (cells) below which a face's light is integrated over its area exactly
#: instead of taken from its centre (see ``kernels.interreflection``).
NEAR = 4.0

#: Opening criterion of the face tree for large scenes: a node of faces stands for them all
#: when ``THETA * distance > radius``. Measured in a 32^3 Cornell box against every face on
#: its own: 12x faster, 1.8% rms error (relative to the mean); but light that enters a room
#: only through a doorway was off by 19% in the mean (one visibility segment per cluster).
THETA = 0.3

#: By default every face is gathered on its own (theta 0, the reference discretisation)
#: while faces x receivers stays below this; above it, the face tree with ``THETA``.
PAIR_BUDGET = 3.0e7

#: Upper limit of ``bounces``: each bounce costs one face-to-face transport.
MAX_BOUNCES = 64

#: The falloff that makes reflection physical, per grid dimension.
PHYSICAL_FALLOFF = {3: "inverse_square", 2: "inverse"}

#: What a Lambertian reflector divides ``albedo * E`` by to get its radiance, per dimension.
LAMBERT_NORM = {3: np.pi, 2: 2.0}


def check_bounces(bounces) -> int:
    """``bounces`` as an int in ``[0, MAX_BOUNCES]``, or a TypeError / ValueError naming it."""
    if isinstance(bounces, bool) or not isinstance(bounces, Integral):
        raise TypeError(f"bounces must be an int, got {bounces!r}")
    if not 0 <= bounces <= MAX_BOUNCES:
        raise ValueError(f"bounces must be in [0, {MAX_BOUNCES}], got {bounces!r}")
    return int(bounces)


def check_physical(lights, ndim: int, what: str):
    """Refuse lights whose falloff gives reflection no physical meaning."""
    want = PHYSICAL_FALLOFF[ndim]
    for k, light in enumerate(lights):
        if light.falloff != want:
            raise ValueError(
                f"{what} needs physical units: in {ndim}D every light must have falloff={want!r} "
                f"({'flatland, 1/r' if ndim == 2 else '1/r**2'}), but lights[{k}].falloff is {light.falloff!r}")


@dataclass
class Surfaces:
    """The surface faces of a grid, as flat arrays (``F`` faces).

    ``cells``: lifted 3D flat cell index of the opaque cell; ``codes``: face index in the output
    order (axis order, minus side then plus side); ``centres`` / ``normals``: lifted 3D
    ``(z, y, x)`` face centre and outward unit normal; ``masks``: per channel 1 where the face is
    a surface; ``albedo``: the cell's albedo times ``masks``.
    """

    cells: np.ndarray
    codes: np.ndarray
    centres: np.ndarray
    normals: np.ndarray
    masks: np.ndarray
    albedo: np.ndarray
    grid: tuple[int, ...]

    @property
    def count(self) -> int:
        return len(self.cells)

    def scatter(self, values: np.ndarray) -> np.ndarray:
        """``(F, 3)`` per-face values -> ``(2 * ndim,) + grid + (3,)``, zero off the surfaces."""
        ndim = len(self.grid)
        out = np.zeros((2 * ndim, int(np.prod(self.grid)), 3), dtype=np.float32)
        out[self.codes, self.cells] = values  # a 2D grid's lifted flat index is its own
        return out.reshape((2 * ndim,) + tuple(self.grid) + (3,))


def surface_faces(absorption: np.ndarray, albedo: np.ndarray | None = None) -> Surfaces:
    """Find every face between an opaque cell and a non-opaque neighbour inside the grid.

    Parameters
    ----------
    absorption : ndarray, shape ``grid + (3,)``
        ``a == 1`` in a channel is opaque in that channel.
    albedo : ndarray, shape ``grid + (3,)``, optional
        Diffuse reflectance per cell (default 0).

    Returns
    -------
    Surfaces
        Faces ordered by face code, then by cell.
    """
    grid = tuple(absorption.shape[:-1])
    ndim = len(grid)
    opaque = absorption >= 1.0
    if albedo is None:
        albedo = np.zeros(absorption.shape, np.float32)
    cells, codes, centres, normals, masks, albedos = [], [], [], [], [], []
    centre = np.stack(np.meshgrid(*[np.arange(n, dtype=np.float64) + 0.5 for n in grid], indexing="ij"), axis=-1)
    for axis in range(ndim):
        for side in (-1, 1):
            # neighbour across the face; outside the grid counts as opaque (no surface)
            neighbour = np.ones_like(opaque)
            src = [slice(None)] * ndim
            dst = [slice(None)] * ndim
            if side < 0:
                dst[axis], src[axis] = slice(1, None), slice(0, -1)
            else:
                dst[axis], src[axis] = slice(0, -1), slice(1, None)
            neighbour[tuple(dst)] = opaque[tuple(src)]
            mask = opaque & ~neighbour
            where = np.flatnonzero(mask.any(axis=-1))
            cells.append(where)
            codes.append(np.full(len(where), 2 * axis + (side > 0), np.int32))
            c = centre.reshape(-1, ndim)[where].copy()
            c[:, axis] += 0.5 * side
            n = np.zeros_like(c)
            n[:, axis] = side
            centres.append(c)
            normals.append(n)
            masks.append(mask.reshape(-1, 3)[where])
            albedos.append(albedo.reshape(-1, 3)[where])
    centres = np.concatenate(centres)
    normals = np.concatenate(normals)
    if ndim == 2:  # lift to the (1, ny, nx) slab, z = 0.5, no normal along z
        centres = np.concatenate([np.full((len(centres), 1), 0.5), centres], axis=1)
        normals = np.concatenate([np.zeros((len(normals), 1)), normals], axis=1)
    masks = np.concatenate(masks).astype(np.float32)
    return Surfaces(cells=np.concatenate(cells).astype(np.int32), codes=np.concatenate(codes),
                    centres=np.ascontiguousarray(centres, np.float32),
                    normals=np.ascontiguousarray(normals, np.float32), masks=masks,
                    albedo=(np.concatenate(albedos).astype(np.float32) * masks), grid=grid)


def launch(kernel, dim, inputs, outputs, device, *, threads: int | None = 1, offset: str | None = None):
    """Every launch of this module goes through here.

    The gather kernels take ``first`` (the first receiver) as their last input (``offset``), so
    a launch over receivers is split over ``threads`` CPU threads (``warp_mas.threads``) into
    pieces that write disjoint outputs: the same values for every thread count. Launches
    without an offset (and the adjoints, which add atomically) run on one thread.
    """
    from .threads import parallel_launch

    dim = tuple(dim) if isinstance(dim, (tuple, list)) else (int(dim),)
    parallel_launch(kernel, dim, inputs, outputs, device=device, threads=threads if offset else 1, offset=offset,
                    record_tape=False)


def _medium(dscene: DeviceScene):
    return [dscene.extinction, dscene.shape_vec, dscene.box_lo, dscene.box_hi, dscene.bricks]


def open_region(absorption: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper (exclusive) corner of the box of cells that are not opaque in some
    channel, in lifted 3D ``(z, y, x)``; an empty box if every cell is opaque."""
    open_ = (absorption < 1.0).any(axis=-1)
    if open_.ndim == 2:
        open_ = open_[None]
    if not open_.any():
        return np.zeros(3, int), np.zeros(3, int)
    lo, hi = [], []
    for axis in range(3):
        where = np.flatnonzero(open_.any(axis=tuple(a for a in range(3) if a != axis)))
        lo.append(where[0])
        hi.append(where[-1] + 1)
    return np.array(lo), np.array(hi)


def surface_medium(dscene: DeviceScene, absorption: np.ndarray):
    """The medium that segments between surfaces and cells cross, trimmed to the box of
    non-opaque cells: every end point of those segments lies in that box, so (the box being
    convex) they never enter a cell outside it, and dropping those cells is exact. It keeps
    the walls of a room from filling every brick, so the march jumps across empty space."""
    lo, hi = open_region(absorption)
    trimmed = np.zeros(volume_shape(absorption.shape[:-1]) + (3,), np.float32)
    lifted = absorption.reshape(trimmed.shape)
    window = tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))
    trimmed[window] = lifted[window]
    flat = trimmed.reshape(-1, 3)
    sigma = wp.array(extinction_of(flat), dtype=wp.vec3, device=dscene.device)
    # the march is not clipped to the (smaller) box of the trimmed cells: a segment that
    # enters a clip box through a corner can start its walk one cell off (measured: 5e-4 of the
    # reflected light moved when one empty cell got a = 1e-6); the empty bricks do the skipping
    bricks = make_bricks(sigma, dscene.shape3, dscene.device, dscene.threads)
    return [sigma, dscene.shape_vec, wp.vec3i(0, 0, 0), wp.vec3i(*dscene.shape3), bricks]


class Transport:
    """The surface faces of a scene on a device, and the three transports between them."""

    def __init__(self, dscene: DeviceScene, absorption: np.ndarray, albedo: np.ndarray | None,
                 near: float | None = None, theta: float | None = None):
        self.dscene = dscene
        self.near = float(NEAR if near is None else near)
        self.device = dscene.device
        self.ndim = dscene.ndim
        self.power = 2 if self.ndim == 3 else 1
        self.surfaces = surface_faces(absorption, albedo)
        s = self.surfaces
        n_open = int((absorption < 1.0).any(axis=-1).sum())
        if theta is None:
            theta = 0.0 if s.count * float(s.count + n_open) <= PAIR_BUDGET else THETA
        self.theta = float(theta)
        self.centres = wp.array(s.centres, dtype=wp.vec3, device=self.device)
        self.normals = wp.array(s.normals, dtype=wp.vec3, device=self.device)
        self.masks = wp.array(s.masks, dtype=wp.vec3, device=self.device)
        self.medium = surface_medium(dscene, absorption)
        self.tree = build_face_tree(s.centres, s.normals)
        t = self.tree
        self._tree_arrays = [wp.array(t.centre, dtype=wp.vec3, device=self.device),
                             wp.array(t.anchor, dtype=wp.vec3, device=self.device),
                             wp.array(t.normal, dtype=wp.vec3, device=self.device),
                             wp.array(t.radius, dtype=float, device=self.device),
                             wp.array(t.leaf, dtype=wp.int32, device=self.device),
                             wp.array(t.skip, dtype=wp.int32, device=self.device)]
        # cells that are not opaque in some channel receive reflected light
        open_ = (absorption < 1.0).reshape(-1, 3)
        self.cell_ids_np = np.flatnonzero(open_.any(axis=1)).astype(np.int32)
        self.cell_ids = wp.array(self.cell_ids_np, dtype=wp.int32, device=self.device)
        self.cell_masks = wp.array(open_[self.cell_ids_np].astype(np.float32), dtype=wp.vec3, device=self.device)

    def direct(self) -> np.ndarray:
        """``(n_lights, F, 3)``: each light's direct irradiance on every surface face."""
        d = self.dscene
        out = wp.zeros((d.n_lights, self.surfaces.count), dtype=wp.vec3, device=self.device)
        if self.surfaces.count:
            launch(ki.light_to_faces, (d.n_lights, self.surfaces.count),
                   _medium(d) + [d.light_positions, d.light_radiance, self.centres, self.normals, self.masks,
                                 self.power], [out], self.device)
        return out.numpy()

    def emitters(self, radiance: np.ndarray):
        """The face tree on the device, emitting the ``(k, F, 3)`` face radiance."""
        em = ki.Emitters()
        (em.centre, em.anchor, em.normal, em.radius, em.leaf, em.skip) = self._tree_arrays
        centre, radius, anchor = self.tree.emission_centres(self.surfaces.centres, radiance)
        em.centre = wp.array(centre, dtype=wp.vec3, device=self.device)
        em.radius = wp.array(radius, dtype=float, device=self.device)
        em.anchor = wp.array(anchor, dtype=wp.vec3, device=self.device)
        em.power = wp.array(self.tree.node_power(radiance), dtype=wp.vec3, device=self.device)
        em.theta = self.theta
        em.near = self.near
        return em

    def to_faces(self, radiance: np.ndarray) -> np.ndarray:
        """``(k, F, 3)`` face radiance -> ``(k, F, 3)`` irradiance it gives the faces."""
        k, n = radiance.shape[:2]
        out = wp.zeros((k, n), dtype=wp.vec3, device=self.device)
        if n:
            launch(ki.faces_to_faces, n, self.medium + [self.emitters(radiance), self.centres, self.normals,
                                                                   self.masks, self.power, 0], [out], self.device,
                   threads=self.dscene.threads, offset="first")
        return out.numpy()

    def to_cells(self, radiance: np.ndarray) -> np.ndarray:
        """``(k, F, 3)`` face radiance -> ``(k, n_cells, 3)`` fluence rate at the cell centres
        (0 in the channels where a cell is opaque)."""
        k = radiance.shape[0]
        n = len(self.cell_ids_np)
        out = np.zeros((k, self.dscene.n_cells, 3), np.float32)
        if n and self.surfaces.count:
            dev = wp.zeros((k, n), dtype=wp.vec3, device=self.device)
            launch(ki.faces_to_cells, n, self.medium + [self.emitters(radiance), self.cell_ids,
                                                                   self.cell_masks, self.power, 0], [dev],
                   self.device, threads=self.dscene.threads, offset="first")
            out[:, self.cell_ids_np] = dev.numpy()
        return out

    def radiance(self, irradiance: np.ndarray) -> np.ndarray:
        """Lambertian outgoing radiance ``albedo * E / pi`` (3D) or ``/ 2`` (flatland)."""
        return irradiance * (self.surfaces.albedo / np.float32(LAMBERT_NORM[self.ndim]))[None]


@dataclass
class Bounced:
    """What :func:`interreflect` returns, per stacked source ``k`` (a light, or their combination).

    ``face_direct`` / ``face_total``: ``(k, F, 3)`` irradiance, direct and direct plus every
    bounce; ``cell_indirect``: ``(k, n_cells, 3)`` reflected fluence rate; ``surfaces``.
    """

    face_direct: np.ndarray
    face_total: np.ndarray
    cell_indirect: np.ndarray
    surfaces: Surfaces


def interreflect(transport: Transport, face_direct: np.ndarray, bounces: int) -> Bounced:
    """Carry ``bounces`` orders of diffuse reflection from the direct face irradiance."""
    total = face_direct.astype(np.float64)
    emitted = np.zeros_like(face_direct)
    e = face_direct
    for _ in range(bounces):
        radiance = transport.radiance(e)
        emitted = emitted + radiance
        e = transport.to_faces(radiance)
        total += e
    if bounces:
        indirect = transport.to_cells(emitted)
    else:
        indirect = np.zeros((face_direct.shape[0], transport.dscene.n_cells, 3), np.float32)
    return Bounced(face_direct=face_direct, face_total=total.astype(np.float32), cell_indirect=indirect,
                   surfaces=transport.surfaces)


def grid_albedo(scene) -> np.ndarray:
    """The scene's albedo grid, zeros where it has none."""
    albedo = getattr(scene, "albedo", None)
    return np.zeros(scene.absorption.shape, np.float32) if albedo is None else albedo


def surface_irradiance(scene, device=None, weights=None) -> np.ndarray:
    """Direct irradiance on every surface face, ``(2 * ndim,) + grid + (3,)``, lights combined
    with ``weights`` (default: all 1)."""
    check_physical(scene.lights, scene.ndim, "surface_irradiance")
    dscene = DeviceScene(scene, device)
    transport = Transport(dscene, scene.absorption, None)
    direct = transport.direct()
    w = np.ones(dscene.n_lights, np.float32) if weights is None else np.asarray(weights, np.float32)
    return transport.surfaces.scatter(np.tensordot(w, direct, axes=1))


def check_theta(theta) -> float | None:
    """``cluster_theta`` as a float in ``[0, 1]`` (None: the default ``THETA``)."""
    if theta is None:
        return None
    if isinstance(theta, bool) or not isinstance(theta, (int, float, np.integer, np.floating)):
        raise TypeError(f"cluster_theta must be a number, got {theta!r}")
    if not 0.0 <= float(theta) <= 1.0:
        raise ValueError(f"cluster_theta must be in [0, 1], got {theta!r}")
    return float(theta)


def add_bounces(result, scene, dscene: DeviceScene, bounces: int, weight: float, theta: float | None = None):
    """Add ``bounces`` orders of reflection to a direct-light ``result`` in place: ``shading``
    and ``per_light`` gain the reflected fluence, and ``surface_irradiance``,
    ``direct_shading``, ``indirect_shading``, ``surface_irradiance_direct`` are set."""
    transport = Transport(dscene, scene.absorption, grid_albedo(scene), theta=check_theta(theta))
    direct = transport.direct()
    n_lights = dscene.n_lights
    grid = dscene.grid
    w = np.full(n_lights, weight, np.float32)
    stacked = result.per_light is not None and n_lights > 1
    source = direct if stacked else np.tensordot(w, direct, axes=1)[None]
    bounced = interreflect(transport, source, bounces)
    shading_direct = np.array(result.shading, copy=True)
    if stacked:
        indirect_cells = np.tensordot(w, bounced.cell_indirect, axes=1)
        result.per_light = (result.per_light + bounced.cell_indirect.reshape((n_lights,) + grid + (3,))).astype(np.float32)
        faces_total = np.tensordot(w, bounced.face_total, axes=1)
        faces_direct = np.tensordot(w, bounced.face_direct, axes=1)
    else:
        indirect_cells = bounced.cell_indirect[0]
        faces_total, faces_direct = bounced.face_total[0], bounced.face_direct[0]
    indirect = indirect_cells.reshape(grid + (3,)).astype(np.float32)
    result.shading = (shading_direct + indirect).astype(np.float32)
    if result.per_light is not None and not stacked:
        result.per_light = result.shading[None].copy() if n_lights == 1 else result.per_light
    result.direct_shading = shading_direct
    result.indirect_shading = indirect
    result.surface_irradiance = transport.surfaces.scatter(faces_total)
    result.surface_irradiance_direct = transport.surfaces.scatter(faces_direct)
    result.bounces = bounces
    result.cluster_theta = transport.theta  # what was used (stats["cluster_theta"])
    result.device_shading = wp.array(result.shading.reshape(-1, 3), dtype=wp.vec3, device=dscene.device)
    if result.per_light is not None:
        result.device_per_light = wp.array(result.per_light.reshape(n_lights, -1, 3), dtype=wp.vec3,
                                           device=dscene.device)
    return result


__all__ = ["MAX_BOUNCES", "Surfaces", "Transport", "surface_faces", "interreflect", "add_bounces",
           "surface_irradiance", "check_bounces", "check_physical"]


def bounce_vjp(scene, cotangent: np.ndarray, bounces: int, weight: float, device=None) -> dict:
    """Gradients of ``sum(cotangent * indirect_shading)`` for ``bounces`` orders of reflection
    (every face on its own, theta 0: the transports are then linear in the radiance and their
    adjoints are ``kernels.interreflection_adjoint``).

    Returns ``{"absorption": ..., "albedo": ...}``, float32 ``grid + (3,)``; the absorption
    gradient is 0 at opaque cells (as for the direct light).
    """
    from .kernels import interreflection_adjoint as ka

    dscene = DeviceScene(scene, device)
    dev = dscene.device
    transport = Transport(dscene, scene.absorption, grid_albedo(scene), theta=0.0)
    s = transport.surfaces
    n_faces = s.count
    grid = dscene.grid
    grad_sigma = wp.zeros(dscene.n_cells, dtype=wp.vec3, device=dev)
    grad_albedo_faces = np.zeros((n_faces, 3), np.float64)
    if n_faces and len(transport.cell_ids_np):
        w = np.full(dscene.n_lights, weight, np.float32)
        direct = transport.direct()
        e = [np.tensordot(w, direct, axes=1)[None]]
        radiance = []
        for _ in range(bounces):
            radiance.append(transport.radiance(e[-1]))
            e.append(transport.to_faces(radiance[-1]))
        total = np.sum(radiance, axis=0).astype(np.float32)
        as_dev = lambda a: wp.array(np.ascontiguousarray(a, np.float32), dtype=wp.vec3, device=dev)  # noqa: E731
        cot = np.asarray(cotangent, np.float32).reshape(-1, 3)[transport.cell_ids_np][None]
        g_total = wp.zeros((1, n_faces), dtype=wp.vec3, device=dev)
        launch(ka.faces_to_cells_adjoint, n_faces,
               transport.medium + [transport.centres, transport.normals, as_dev(total), transport.cell_ids,
                                   transport.cell_masks, as_dev(cot), transport.power, transport.near],
               [g_total, grad_sigma], dev)
        g_total = g_total.numpy().astype(np.float64)
        g_e = np.zeros_like(g_total)
        norm = LAMBERT_NORM[transport.ndim]
        for k in range(bounces, 0, -1):
            g_l = g_total.copy()
            if np.any(g_e):
                g_from_e = wp.zeros((1, n_faces), dtype=wp.vec3, device=dev)
                launch(ka.faces_to_faces_adjoint, n_faces,
                       transport.medium + [transport.centres, transport.normals, transport.masks,
                                           as_dev(radiance[k - 1]), as_dev(g_e), transport.power, transport.near],
                       [g_from_e, grad_sigma], dev)
                g_l += g_from_e.numpy()
            grad_albedo_faces += g_l[0] * e[k - 1][0] / norm
            g_e = g_l * (s.albedo / norm)[None]
        g_lights = as_dev(np.repeat((g_e * weight).astype(np.float32), dscene.n_lights, axis=0))
        launch(ka.light_to_faces_adjoint, (dscene.n_lights, n_faces),
               _medium(dscene) + [dscene.light_positions, dscene.light_radiance, transport.centres, transport.normals,
                                  transport.masks, transport.power, g_lights], [grad_sigma], dev)
    a = scene.absorption.reshape(-1, 3).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        grad_a = np.where(a < 1.0, grad_sigma.numpy() / (1.0 - a), 0.0)
    grad_albedo = np.zeros((dscene.n_cells, 3), np.float64)
    np.add.at(grad_albedo, s.cells, grad_albedo_faces * s.masks)
    return {"absorption": grad_a.reshape(grid + (3,)).astype(np.float32),
            "albedo": grad_albedo.reshape(grid + (3,)).astype(np.float32)}
