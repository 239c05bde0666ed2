"""Numeric limits: record overflow is refused before any work, exact mode has no floor on deep
shadows, the Bresenham fixed-point floor is where the README says, and float32 overflow of the
shading is refused in the precision the kernels use."""

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.limits import MAX_SAMPLES, boundary_cell_count, check_record_limits

from devices import DEVICE

INT64_MAX = 2**63 - 1
FLOAT32_MAX = float(np.finfo(np.float32).max)


def one_cell(**light):
    return wm.Scene(absorption=np.zeros((1, 1, 3), np.float32), lights=[wm.PointLight(position=(0.5, 0.5), **light)])


# -- record limits ------------------------------------------------------------------------------


def test_bresenham_ray_limit_is_what_an_int64_sum_of_2_40_per_ray_holds():
    """2**23 - 1 rays of T = 1 fit, one more wraps: computed here from the format."""
    fit = INT64_MAX // 2**40
    assert fit * 2**40 <= INT64_MAX < (fit + 1) * 2**40
    check_record_limits((1, 1, fit), "bresenham", 1)  # a 1 x 1 x n row: every cell a boundary cell
    with pytest.raises(ValueError, match=r"grid shape \(1, 1, 8388608\)"):
        check_record_limits((1, 1, fit + 1), "bresenham", 1)
    check_record_limits((1, 1, fit + 1), "exact", 1)  # float records: no such limit


@pytest.mark.parametrize("grid", [(1,), (2, 2), (3, 5), (1, 4, 4), (3, 4, 5), (7, 1, 3)])
def test_boundary_cell_count_counts_the_boundary(grid):
    idx = np.indices(grid).reshape(len(grid), -1).T
    expected = int(np.any((idx == 0) | (idx == np.array(grid) - 1), axis=1).sum())
    assert boundary_cell_count(grid) == expected


def test_too_many_bresenham_rays_are_refused_before_any_work():
    """The issue's (1, 2900, 2900) grid: 8.41e6 rays through the light's cell (it shaded -0.995)."""
    a = np.ones((1, 2900, 2900, 3), np.float32)
    a[0, 1450, 1450] = 0.0
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=(0.5, 1450.5, 1450.5))])
    with pytest.raises(ValueError, match=r"grid shape \(1, 2900, 2900\)"):
        wm.propagate(scene, method="bresenham", device=DEVICE)


def test_many_exact_samples_do_not_wrap():
    """9e6 samples of T = 1 (past 2**23, where the fixed-point sum wrapped to -0.864)."""
    result = wm.propagate(one_cell(), method="exact", samples=9_000_000, device=DEVICE)
    np.testing.assert_array_equal(result.shading, np.ones((1, 1, 3), np.float32))
    assert result.blackboard.ray_count.item() == 9_000_000


@pytest.mark.parametrize("samples", [MAX_SAMPLES + 1, 2**31, 2**32 + 4])
def test_samples_past_the_float32_index_limit_are_refused(samples):
    with pytest.raises(ValueError, match=f"samples={samples}"):
        wm.propagate(one_cell(), method="exact", samples=samples, device=DEVICE)


# -- deep shadows -------------------------------------------------------------------------------


def row_scene(tau_per_cell, n, method_light=(0.5, 0.5), intensity=1.0):
    a = np.zeros((1, n, 3), np.float32)
    a[0, 1:] = np.float32(-np.expm1(-tau_per_cell))
    return wm.Scene(absorption=a, lights=[wm.PointLight(position=method_light, intensity=intensity)]), a


def test_bresenham_floor_is_2_to_the_minus_40():
    """Bresenham deposits truncate T to a multiple of 2**-40 (README, precision limits): T just
    above the floor keeps its truncated value, T below it reads 0. Each cell of a 1-row grid is
    reached by rays of the same T, so the mean is the truncated T itself."""
    scene, a = row_scene(3.0, 12)
    result = wm.propagate(scene, method="bresenham", device=DEVICE)
    t = np.cumprod(np.float32(1) - a[0, :, 0].astype(np.float32), dtype=np.float32)  # the rays' float32 products
    expected = np.floor(t.astype(np.float64) * 2.0**40) / 2.0**40
    np.testing.assert_allclose(result.shading[0, :, 0], expected, rtol=1e-6, atol=0)
    assert t[9] > 2.0**-40 > t[10]  # tau 27 and 30
    assert result.shading[0, 9, 0] > 0 and result.shading[0, 10, 0] == 0.0
    exact = wm.propagate(scene, method="exact", device=DEVICE)
    assert exact.shading[0, 10, 0] == pytest.approx(np.exp(-3.0 * 9.5), rel=1e-4)


# -- float32 overflow ---------------------------------------------------------------------------


@pytest.mark.parametrize("light", [dict(intensity=1e39), dict(color=(1e39, 1.0, 1.0)),
                                   dict(intensity=1e30, color=(1.0, 1e30, 1.0))])
def test_light_radiance_past_float32_is_refused(light):
    with pytest.raises(ValueError, match="intensity"):
        wm.PointLight(position=(0.5, 0.5), **light)


def test_falloff_and_sum_past_float32_are_refused_and_the_largest_legal_light_is_finite():
    with pytest.raises(ValueError, match="falloff"):
        wm.propagate(one_cell(intensity=2e38, falloff="inverse"), device=DEVICE)
    with pytest.raises(ValueError, match="falloff"):
        wm.propagate(one_cell(intensity=1e38, falloff="inverse_square"), device=DEVICE)
    two = wm.Scene(absorption=np.zeros((1, 2, 3), np.float32),
                   lights=[wm.PointLight(position=(0.5, 0.5), intensity=2e38)] * 2)
    with pytest.raises(ValueError, match="combine='sum'"):
        wm.propagate(two, combine="sum", device=DEVICE)
    mean = wm.propagate(two, combine="mean", device=DEVICE)
    assert np.all(np.isfinite(mean.shading)) and mean.shading.max() == pytest.approx(2e38, rel=1e-6)
    for method in ("bresenham", "exact"):
        top = wm.propagate(one_cell(intensity=FLOAT32_MAX), method=method, device=DEVICE)
        assert np.all(np.isfinite(top.shading)) and top.shading.max() == np.float32(FLOAT32_MAX)


def test_several_lights_combine_in_fixed_point_below_the_combined_floor():
    """The README's limit of the fixed-point combination: per-light values keep T = 1e-30, the
    combined shading of two lights floors it (2**-61 of the brightest possible sum)."""
    n = 40
    a = np.zeros((1, n, 3), np.float32)
    a[0, 1:] = np.float32(-np.expm1(-69.0 / (n - 1.5)))
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=(0.5, 0.5))] * 2)
    result = wm.propagate(scene, method="exact", device=DEVICE)
    assert result.per_light[0, 0, -1, 0] == pytest.approx(np.exp(-69.0), rel=1e-3)
    assert result.shading[0, -1, 0] == 0.0
    assert result.shading[0, 20, 0] == pytest.approx(result.per_light[0, 0, 20, 0], rel=1e-6)  # T = 2e-16: kept
