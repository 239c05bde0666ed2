"""``warp_mas.inverse_design``: Adam on sigmoid-parameterised absorption recovers a cast shadow."""

from __future__ import annotations

import numpy as np
import pytest

from warp_mas.inverse_design import optimize_absorption, shadow_example_2d, shadow_example_3d

from devices import DEVICE


@pytest.mark.parametrize("example,shape,method", [
    (shadow_example_2d, (32, 40), "bresenham"),
    (shadow_example_2d, (32, 40), "exact"),
    (shadow_example_3d, (12, 12, 12), "bresenham"),
    (shadow_example_3d, (12, 12, 12), "exact"),
])
def test_loss_falls_a_hundredfold(example, shape, method):
    problem = example(shape, method=method, device=DEVICE)
    absorption, losses = optimize_absorption(problem.scene, problem.target, problem.region_mask, steps=80, lr=0.2,
                                             method=method, device=DEVICE, target_mask=problem.target_mask)
    assert losses.shape == (81,)
    assert losses[0] > 1e-2  # the start (a = 0.5 everywhere in the region) is far off
    assert losses[-1] < losses[0] / 100
    # only the design region changed, and it stayed a valid absorption
    outside = ~problem.region_mask
    np.testing.assert_array_equal(absorption[outside], problem.scene.absorption[outside])
    inside = absorption[problem.region_mask]
    assert np.all((inside > 0) & (inside < 1))
    # the result casts the target: the loss of the returned absorption is the last entry
    from warp_mas.propagate import propagate

    shading = propagate(problem.scene.replace(absorption=absorption), method=method, device=DEVICE).shading
    mse = float(np.mean((shading[problem.target_mask] - problem.target[problem.target_mask]) ** 2))
    np.testing.assert_allclose(mse, losses[-1], rtol=1e-4)


def test_target_casts_a_shadow_on_the_wall():
    problem = shadow_example_2d((32, 40), device=DEVICE)
    wall = problem.target[problem.target_mask]
    assert wall.min() < 0.2 and wall.max() > 0.99  # a dark letter shadow on a lit wall
    assert not (problem.region_mask & problem.target_mask).any()
    assert np.all(problem.truth[~problem.region_mask] == 0)  # the letter lies in the design region


def test_arguments_are_validated():
    problem = shadow_example_2d((16, 16), device=DEVICE)
    args = (problem.scene, problem.target, problem.region_mask)
    with pytest.raises(ValueError, match="target must have shape"):
        optimize_absorption(problem.scene, problem.target[:-1], problem.region_mask, device=DEVICE)
    with pytest.raises(ValueError, match="region_mask must be a boolean array of the grid's shape"):
        optimize_absorption(problem.scene, problem.target, problem.region_mask[:-1], device=DEVICE)
    with pytest.raises(TypeError, match="region_mask must be a boolean array"):
        optimize_absorption(problem.scene, problem.target, problem.region_mask.astype(int), device=DEVICE)
    with pytest.raises(ValueError, match="region_mask must select at least one cell"):
        optimize_absorption(problem.scene, problem.target, np.zeros_like(problem.region_mask), device=DEVICE)
    with pytest.raises(ValueError, match="lr must be > 0"):
        optimize_absorption(*args, steps=3, lr=0.0, device=DEVICE)
    with pytest.raises(ValueError, match="init must be in"):
        optimize_absorption(*args, steps=3, init=1.0, device=DEVICE)
    with pytest.raises(ValueError, match="steps must be an int"):
        optimize_absorption(*args, steps=-1, device=DEVICE)
