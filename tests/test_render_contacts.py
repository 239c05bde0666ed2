"""Camera rays that only touch an opaque cell at an edge or corner pass it (length 0 there),
whatever the clip box and so the start of the walk: the view uses the exact march's walk, with
crossings from the plane index."""

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.render import Camera, render_view

from devices import DEVICE

BACKGROUND = (0.2, 0.3, 0.4)


@pytest.mark.parametrize("specks", [False, True])
@pytest.mark.parametrize("eye, direction, opaque", [
    # in the layer z = 4.5, through the lattice points (y, x) = (9 - s, s): the cells (4, 3, 4)
    # and (4, 4, 5) touch the ray only at their corner (y, x) = (4, 5)
    ((4.5, 9.0, 0.0), (0.0, -1.0, 1.0), [(4, 3, 4), (4, 4, 5)]),
    # along a cube diagonal through the vertices (9 - s, 9 - s, s): of the 8 cells around the
    # vertex (5, 5, 4), all but (5, 5, 3) (before it) and (4, 4, 4) (after it) only touch it
    ((9.0, 9.0, 0.0), (-1.0, -1.0, 1.0),
     [(z, y, x) for z in (4, 5) for y in (4, 5) for x in (3, 4) if (z, y, x) not in ((5, 5, 3), (4, 4, 4))]),
])
def test_a_ray_through_an_opaque_cells_corner_is_not_stopped(specks, eye, direction, opaque):
    a = np.zeros((10, 10, 10, 3), np.float32)
    for cell in opaque:
        a[cell] = 1.0
    if specks:  # absorption far away: the clip box is the whole grid, the walk starts at its face
        a[0, 0, 9, 1] = a[9, 9, 0, 1] = a[0, 9, 0, 1] = a[9, 0, 9, 1] = 1e-6
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=(0.5, 0.5, 0.5))])
    shading = np.ones((10, 10, 10, 3), np.float32)
    eye = np.array(eye)
    camera = Camera(position=tuple(eye), look_at=tuple(eye + np.array(direction)), fov_deg=20.0, size=(1, 1))
    pixel = render_view(scene, shading, camera, background=BACKGROUND, ambient=0.0, albedo=0.0, samples=1, device=DEVICE)[0, 0]
    np.testing.assert_allclose(pixel, BACKGROUND, rtol=1e-5)
