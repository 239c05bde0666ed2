"""The camera view's emission-absorption medium against its closed form.

A slab of constant absorption and constant shading ``S``, seen through by a ray of length ``L``
inside it, gives ``S * albedo * (sigma_min / sigma) * (1 - exp(-sigma L)) + exp(-sigma L) * bg``
per channel (grey scattering ``albedo * min(sigma)``; for a grey medium the ratio is 1). The
thick slab (``T < 1e-2``) is checked tightly, so an early stop of the march shows.
"""

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.render import Camera, render_view

from devices import DEVICE

SHADING = np.array([0.7, 0.4, 0.2])
BACKGROUND = (0.1, 0.2, 0.3)
GRID = (12, 12, 24)
SLAB = (5, 15)  # x range of the slab


def slab_scene(a):
    absorption = np.zeros(GRID + (3,), np.float32)
    absorption[:, :, SLAB[0]:SLAB[1]] = np.asarray(a, np.float32)
    scene = wm.Scene(absorption=absorption, lights=[wm.PointLight(position=(6.5, 6.5, 2.5))])
    shading = np.broadcast_to(SHADING.astype(np.float32), GRID + (3,)).copy()
    return scene, shading


def closed_form(a, length, albedo):
    sigma = -np.log1p(-np.asarray(a, np.float64))
    t = np.exp(-sigma * length)
    return SHADING * albedo * (sigma.min() / sigma) * (1.0 - t) + t * np.asarray(BACKGROUND), t


@pytest.mark.parametrize("a, albedo, rtol", [((0.2, 0.2, 0.2), 0.6, 2e-6), ((0.1, 0.3, 0.5), 0.8, 2e-6),
                                             ((0.5, 0.5, 0.5), 1.0, 1e-5), ((0.6, 0.7, 0.9), 0.5, 1e-5)])
@pytest.mark.parametrize("direction", [(0.0, 0.0, 1.0), (0.3, -0.2, 1.0)])
def test_slab_matches_the_emission_absorption_integral(a, albedo, rtol, direction):
    scene, shading = slab_scene(a)
    eye = np.array([6.3, 6.4, -3.0])
    d = np.asarray(direction)
    camera = Camera(position=tuple(eye), look_at=tuple(eye + 10 * d), fov_deg=30.0, size=(1, 1))
    pixel = render_view(scene, shading, camera, background=BACKGROUND, albedo=albedo, ambient=0.0,
                        samples=1, device=DEVICE)[0, 0].astype(np.float64)
    length = (SLAB[1] - SLAB[0]) * np.linalg.norm(d) / d[2]
    expected, t = closed_form(a, length, albedo)
    if a[0] >= 0.5:
        assert t.max() < 1e-2  # thick: most of the glow comes from deep inside
    np.testing.assert_allclose(pixel, expected, rtol=rtol, atol=1e-7)
