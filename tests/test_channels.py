"""A filter opaque in some channels only stops those channels: rays go on in the others, in both
methods (Bresenham stops a ray only when every channel is exactly 0)."""

import numpy as np
import pytest

import warp_mas as wm

from devices import DEVICE


@pytest.mark.parametrize("method", ["bresenham", "exact"])
@pytest.mark.parametrize("blocked", [(1.0, 1.0, 0.0), (0.0, 1.0, 1.0), (1.0, 0.0, 1.0)])
def test_a_wall_opaque_in_two_channels_passes_the_third(method, blocked):
    a = np.zeros((9, 11, 3), np.float32)
    a[:, 5] = blocked
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=(4.5, 1.5))])
    result = wm.propagate(scene, method=method, device=DEVICE)
    passed = 1.0 - np.asarray(blocked, np.float32)
    np.testing.assert_array_equal(result.shading[:, :5], np.ones((9, 5, 3), np.float32))
    np.testing.assert_array_equal(result.shading[:, 6:], np.broadcast_to(passed, (9, 5, 3)))
