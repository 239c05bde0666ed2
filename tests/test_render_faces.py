"""A surface takes the light of the cell in front of the face the camera ray hits, for every
axis and both directions: the hit cell's own shading (0 for an opaque cell) must not be used."""

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.render import Camera, render_view

from devices import DEVICE


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1, -1])
def test_surface_shows_the_shading_in_front_of_the_hit_face(axis, sign):
    n = 9
    a = np.zeros((n, n, n, 3), np.float32)
    a[4, 4, 4] = 1.0
    shading = np.zeros((n, n, n, 3), np.float32)
    front = [4, 4, 4]
    front[axis] -= sign  # the ray comes from the minus side when sign = 1
    shading[tuple(front)] = (0.25, 0.5, 0.75)
    eye = np.full(3, 4.5)
    eye[axis] = 4.5 - sign * 3.0
    d = np.zeros(3)
    d[axis] = sign
    # the light sits at the eye: the face normal points straight at it (n . l = 1)
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=tuple(eye))])
    camera = Camera(position=tuple(eye), look_at=tuple(eye + d), up=(0.0, 1.0, 0.0) if axis == 0 else (1.0, 0.0, 0.0),
                    fov_deg=10.0, size=(1, 1))
    pixel = render_view(scene, shading, camera, background=(0.0, 0.0, 0.0), ambient=0.0, samples=1, colors=None,
                         device=DEVICE)[0, 0]
    np.testing.assert_allclose(pixel, (0.25, 0.5, 0.75), rtol=1e-5)
