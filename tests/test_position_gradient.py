"""The light-position gradient on its own (``backward(want_position=True)`` without absorption
gradients, which walks only the absorbing box) against float64 central differences of the
independent oracle, with the light outside that box. The light positions are irrational-looking
on purpose: from a light on a rational line through lattice corners, some segments pass exactly
through a corner, where the optical depth has a kink and central differences average the
two one-sided derivatives."""

import numpy as np
import pytest
import warp as wp

import warp_mas as wm
from warp_mas.gradients import DifferentiablePropagation

from devices import DEVICE
from exact_oracle import transmittance_terms


def oracle_loss(absorption, position, G, radiance, falloff):
    grid = absorption.shape[:-1]
    cells = np.stack(np.unravel_index(np.arange(int(np.prod(grid))), grid), axis=1)
    tau, opaque = transmittance_terms(absorption, position, cells)
    assert not opaque.any()
    r = np.maximum(np.linalg.norm(cells + 0.5 - np.asarray(position), axis=1), 0.5)
    f = {"none": np.ones_like(r), "inverse": 1.0 / r, "inverse_square": 1.0 / r ** 2}[falloff]
    shading = radiance[None, :] * np.exp(-tau) * f[:, None]
    return float((G.reshape(-1, 3) * shading).sum())


@pytest.mark.parametrize("grid, box, light, falloff", [
    ((12, 14), (slice(3, 8), slice(4, 9)), (1.3137, 10.7071), "inverse_square"),
    ((12, 14), (slice(5, 11), slice(1, 6)), (2.6181, 12.2361), "none"),
    ((7, 8, 9), (slice(2, 5), slice(3, 7), slice(1, 5)), (5.7183, 1.2247, 7.4142), "inverse"),
])
def test_position_gradient_alone_matches_finite_differences(grid, box, light, falloff):
    rng = np.random.default_rng(7)
    a = np.zeros(grid + (3,), np.float32)
    a[box] = rng.uniform(0.05, 0.8, a[box].shape)
    color, intensity = (0.9, 0.5, 0.3), 1.7
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=light, color=color, intensity=intensity,
                                                         falloff=falloff)])
    G = rng.normal(size=grid + (3,))
    engine = DifferentiablePropagation(scene, "exact", "mean", device=DEVICE)
    state = engine.forward(engine.absorption_array())
    shading_grad = wp.array(G.reshape(-1, 3).astype(np.float32), dtype=wp.vec3, device=engine.device)
    grad = engine.backward(state, shading_grad, want_position=True)[0, 3 - len(grid):]

    radiance = np.float64(intensity) * np.asarray(color)
    eps = 1e-5
    fd = []
    for i in range(len(grid)):
        up, down = np.array(light, np.float64), np.array(light, np.float64)
        up[i] += eps
        down[i] -= eps
        fd.append((oracle_loss(a, up, G, radiance, falloff) - oracle_loss(a, down, G, radiance, falloff)) / (2 * eps))
    fd = np.array(fd)
    assert np.linalg.norm(grad - fd) <= 1e-3 * np.linalg.norm(fd), (grad, fd)
