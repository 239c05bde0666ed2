"""Mitsuba 3 as an outside reference for diffuse interreflection in voxel scenes.

The voxel scene (absorption and albedo arrays, grid coordinates ``(z, y, x)`` used as Mitsuba's
``(x, y, z)``; a mirror image changes no irradiance) becomes one OBJ mesh of unit squares per
albedo: every face between an opaque cell and an empty neighbour, with a two-sided ``diffuse``
BSDF; the light is a ``point`` emitter (intensity in W/sr, so it gives ``I cos / r**2``).
Probes are Mitsuba ``irradiancemeter`` sensors on tiny shapes:

- fluence rate at a point: a sphere of radius ``r``; its mean irradiance is a quarter of the
  fluence rate;
- irradiance on a face: a square of side ``s`` a hair off the face centre, facing out.

A point light cannot be hit by a ray, so the sensors see only light that comes off surfaces:
with ``max_depth = N + 1`` (one segment from the sensor to a surface, then up to N - 1 more,
each vertex sampling the light) they measure the first ``N`` orders of reflection, which is
what ``indirect_shading`` and ``surface_irradiance - surface_irradiance_direct`` hold for
``bounces = N``. ``max_depth = 1`` measures nothing (checked by the test).

Only NumPy and Mitsuba here: nothing from warp_mas (an oracle never imports what it checks).
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np


def surface_quads(absorption: np.ndarray, albedo: np.ndarray):
    """Per distinct albedo: (albedo, (n, 4, 3) quad corners). Faces between an opaque cell and
    an empty, in-grid neighbour."""
    opaque = absorption.min(axis=-1) >= 1.0
    empty = absorption.max(axis=-1) <= 0.0
    groups: dict[tuple, list] = {}
    shape = opaque.shape
    for axis in range(3):
        for side in (-1, 1):
            nb = np.zeros_like(empty)
            src = [slice(None)] * 3
            dst = [slice(None)] * 3
            if side < 0:
                dst[axis], src[axis] = slice(1, None), slice(0, -1)
            else:
                dst[axis], src[axis] = slice(0, -1), slice(1, None)
            nb[tuple(dst)] = empty[tuple(src)]
            for idx in np.argwhere(opaque & nb):
                centre = idx + 0.5
                centre[axis] += 0.5 * side
                u, v = [a for a in range(3) if a != axis]
                corners = []
                for du, dv in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)):
                    c = centre.copy()
                    c[u] += du
                    c[v] += dv
                    corners.append(c)
                key = tuple(np.round(albedo[tuple(idx)], 6))
                groups.setdefault(key, []).append(corners)
    del shape
    return [(np.array(k), np.array(v)) for k, v in groups.items()]


def write_obj(path: str, quads: np.ndarray):
    with open(path, "w") as f:
        for q in quads:
            for c in q:
                f.write(f"v {c[0]:.6f} {c[1]:.6f} {c[2]:.6f}\n")
        for i in range(len(quads)):
            b = 4 * i + 1
            f.write(f"f {b} {b + 1} {b + 2}\nf {b} {b + 2} {b + 3}\n")


class MitsubaProbes:
    """A Mitsuba scene of the voxel surfaces, the light and one sensor per probe."""

    def __init__(self, absorption, albedo, light_position, intensity, *, fluence_points=(), face_probes=(),
                 variant="llvm_ad_rgb", max_depth=3, sphere_radius=0.02, square_side=0.1):
        import mitsuba as mi

        mi.set_variant(variant)
        self.mi = mi
        self.tmp = tempfile.TemporaryDirectory()
        scene = {"type": "scene", "integrator": {"type": "path", "max_depth": int(max_depth)},
                 "light": {"type": "point", "position": [float(v) for v in light_position],
                           "intensity": {"type": "rgb", "value": [float(v) for v in np.broadcast_to(intensity, 3)]}}}
        for k, (rho, quads) in enumerate(surface_quads(np.asarray(absorption), np.asarray(albedo))):
            path = os.path.join(self.tmp.name, f"mesh{k}.obj")
            write_obj(path, quads)
            scene[f"mesh{k}"] = {"type": "obj", "filename": path, "face_normals": True,
                                 "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse",
                                                                       "reflectance": {"type": "rgb",
                                                                                       "value": rho.tolist()}}}}
        def meter():
            return {"type": "irradiancemeter", "film": {"type": "hdrfilm", "width": 1, "height": 1,
                                                        "rfilter": {"type": "box"}, "pixel_format": "rgb"}}

        # one scene per probe (Mitsuba 3.9 refuses a second sensor-carrying sphere in a scene)
        self.kinds, self.scenes = [], []
        for p in fluence_points:
            probe = {"type": "sphere", "center": [float(v) for v in p], "radius": sphere_radius, "sensor": meter()}
            self.scenes.append(mi.load_dict({**scene, "probe": probe}))
            self.kinds.append("fluence")
        for centre, normal in face_probes:
            centre = np.asarray(centre, float) + 1e-3 * np.asarray(normal, float)
            probe = {"type": "rectangle", "to_world": _square_to_world(mi, centre, np.asarray(normal, float), square_side),
                     "sensor": meter()}
            self.scenes.append(mi.load_dict({**scene, "probe": probe}))
            self.kinds.append("irradiance")

    def measure(self, spp: int, seed: int = 0) -> tuple[np.ndarray, float]:
        """``(values (n_probes, 3), seconds)``: fluence rate at the points, irradiance on the faces."""
        out = []
        start = time.perf_counter()
        for scene, kind in zip(self.scenes, self.kinds):
            img = np.array(self.mi.render(scene, spp=int(spp), seed=seed)).reshape(-1)[:3]
            out.append(img * 4.0 if kind == "fluence" else img)
        return np.array(out), time.perf_counter() - start


def _square_to_world(mi, centre, normal, side):
    """A Mitsuba rectangle (``[-1, 1]^2`` at z = 0, normal +z) scaled to ``side`` and turned to
    face ``normal`` at ``centre``."""
    z = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0] = x * side / 2
    m[:3, 1] = y * side / 2
    m[:3, 2] = z
    m[:3, 3] = centre
    return mi.ScalarTransform4f(m.tolist())
