"""Warp propagation against the reference agents, the NumPy baseline and analytic physics."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import warp_mas as wm
from warp_mas.numpy_baseline import bresenham_blackboard
from warp_mas.reference import reference_propagate

from devices import DEVICE, GPUS


def random_scene(seed, shape, n_lights, falloffs=("none", "inverse", "inverse_square")):
    """Every material kind: empty, opaque, grey and tinted semi-opaque, channel-opaque."""
    rng = np.random.default_rng(seed)
    kind = rng.integers(0, 5, size=shape)
    a = np.zeros(shape + (3,), np.float32)
    a[kind == 1] = 1.0
    a[kind == 2] = rng.uniform(0.0, 1.0, size=(int((kind == 2).sum()), 1))
    a[kind == 3] = rng.uniform(0.0, 1.0, size=(int((kind == 3).sum()), 3))
    a[kind == 4] = np.array([1.0, 0.2, 0.0], np.float32)
    a[rng.random(shape) < 0.5] = 0.0  # plenty of empty cells so rays go far
    lights = [
        wm.PointLight(
            position=tuple(rng.uniform(0, 1, len(shape)) * np.array(shape)),
            color=tuple(rng.uniform(0.2, 1.0, 3)),
            intensity=float(rng.uniform(0.5, 3.0)),
            falloff=str(rng.choice(falloffs)),
        )
        for _ in range(n_lights)
    ]
    return wm.Scene(absorption=a, lights=lights)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    shape=st.one_of(
        st.tuples(st.integers(1, 14), st.integers(1, 14)),
        st.tuples(st.integers(1, 7), st.integers(1, 7), st.integers(1, 7)),
    ),
    n_lights=st.integers(1, 4),
    combine=st.sampled_from(["mean", "sum"]),
)
def test_kernels_equal_reference_agents(seed, shape, n_lights, combine):
    scene = random_scene(seed, shape, n_lights)
    ref = reference_propagate(scene, combine=combine)
    res = wm.propagate(scene, method="bresenham", combine=combine, device=DEVICE)
    np.testing.assert_array_equal(res.blackboard.ray_count, ref.ray_count.reshape(res.blackboard.ray_count.shape))
    np.testing.assert_allclose(res.per_light, ref.per_light, atol=1e-6, rtol=1e-6)
    np.testing.assert_allclose(res.shading, ref.shading, atol=1e-6, rtol=1e-6)
    assert res.stats["work"] == ref.steps


@pytest.mark.parametrize("shape", [(40, 33), (12, 10, 14)])
def test_kernels_equal_numpy_baseline(shape):
    scene = random_scene(7, shape, 3)
    res = wm.propagate(scene, device=DEVICE)
    tsum, count, steps = bresenham_blackboard(scene.absorption, scene.light_positions, np.float32)
    np.testing.assert_array_equal(res.blackboard.ray_count, count)
    np.testing.assert_allclose(res.blackboard.transmittance_sum, tsum, rtol=1e-6, atol=1e-4)
    assert res.stats["work"] == steps


@pytest.mark.parametrize("axis", [0, 1])
def test_attenuation_along_an_axis_is_one_minus_a_per_cell(axis):
    n = 12
    a = np.zeros((n, n, 3), np.float32)
    a[...] = (0.1, 0.25, 0.5)
    pos = [n / 2, n / 2]
    pos[axis] = 0.5
    scene = wm.Scene(a, [wm.PointLight(tuple(pos))])
    res = wm.propagate(scene, device=DEVICE)
    line = res.shading[:, n // 2] if axis == 0 else res.shading[n // 2, :]
    k = np.arange(1, n + 1)[:, None]
    np.testing.assert_allclose(line, (1 - np.array([0.1, 0.25, 0.5])) ** k, rtol=1e-5)


def test_attenuation_along_an_axis_3d():
    a = np.full((9, 5, 5, 3), 0.2, np.float32)
    scene = wm.Scene(a, [wm.PointLight((0.5, 2.5, 2.5))])
    res = wm.propagate(scene, device=DEVICE)
    np.testing.assert_allclose(res.shading[:, 2, 2, 0], 0.8 ** np.arange(1, 10), rtol=1e-5)


def test_colour_filter_removes_only_its_channels():
    a = np.zeros((20, 20, 3), np.float32)
    a[8:10, :] = (0.0, 1.0, 0.0)  # a green-absorbing filter across the room
    scene = wm.Scene(a, [wm.PointLight((2.5, 10.5), color=(1.0, 0.8, 0.6))])
    for method in ("bresenham", "exact"):
        res = wm.propagate(scene, method=method, device=DEVICE)
        behind = res.shading[12:]
        np.testing.assert_allclose(behind[..., 0], 1.0, rtol=1e-6)
        np.testing.assert_allclose(behind[..., 2], 0.6, rtol=1e-6)
        np.testing.assert_array_equal(behind[..., 1], 0.0)


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_opaque_box_umbra_and_lit_region_match_geometry(method):
    n = 64
    a = np.zeros((n, n, 3), np.float32)
    a[20:24, 28:36] = 1.0  # box rows [20, 24), columns [28, 36)
    light = np.array([4.5, 32.5])  # a cell centre: where Bresenham rays start
    scene = wm.Scene(a, [wm.PointLight(tuple(light))])
    lit = wm.propagate(scene, method=method, device=DEVICE).shading[..., 0] > 0
    centres = np.stack(np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5, indexing="ij"), -1)
    # analytic shadow: the segment from the light to the centre crosses the box's near face
    # (y = 20) between x = 28 and x = 36, and the centre lies beyond that face
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (20.0 - light[0]) / (centres[..., 0] - light[0])
        x_at_face = light[1] + t * (centres[..., 1] - light[1])
    shadow = (centres[..., 0] > 24) & (x_at_face > 28) & (x_at_face < 36)
    inside = np.zeros((n, n), bool)
    inside[20:24, 28:36] = True
    # cells at least one cell away from the shadow's edge are decided exactly
    scale = (centres[..., 0] - light[0]) / (20 - light[0])  # face distance -> row distance
    with np.errstate(invalid="ignore"):
        edge = (np.abs(x_at_face - 28) * scale < 1.0) | (np.abs(x_at_face - 36) * scale < 1.0)
    sure = ~edge & ~inside & (centres[..., 0] > 24)
    assert np.all(~lit[sure & shadow]), "light leaked into the umbra"
    assert np.all(lit[sure & ~shadow]), "lit region beside the box is dark"
    above = centres[..., 0] < 20
    assert np.all(lit[above])


def test_empty_grid_is_lit_everywhere():
    for shape in [(17, 23), (6, 9, 7)]:
        scene = wm.Scene(np.zeros(shape + (3,), np.float32), [wm.PointLight(tuple(np.array(shape) / 3), color=(1, 0.5, 0.25))])
        for method in ("bresenham", "exact"):
            res = wm.propagate(scene, method=method, device=DEVICE)
            np.testing.assert_allclose(res.shading, np.broadcast_to([1, 0.5, 0.25], res.shading.shape), rtol=1e-6)


def test_mean_and_sum_combine():
    scene = random_scene(3, (16, 16), 3, falloffs=("none",))
    mean = wm.propagate(scene, combine="mean", device=DEVICE)
    total = wm.propagate(scene, combine="sum", device=DEVICE)
    np.testing.assert_allclose(mean.shading, mean.per_light.mean(axis=0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(total.shading, total.per_light.sum(axis=0), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(total.shading, 3 * mean.shading, rtol=1e-5, atol=1e-7)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.0, 50.0), method=st.sampled_from(["bresenham", "exact"]))
def test_linear_in_intensity(seed, scale, method):
    scene = random_scene(seed, (10, 12), 2)
    scaled = scene.replace(lights=[wm.PointLight(l.position, l.color, l.intensity * scale, l.falloff) for l in scene.lights])
    a = wm.propagate(scene, method=method, device=DEVICE)
    b = wm.propagate(scaled, method=method, device=DEVICE)
    np.testing.assert_allclose(b.shading, scale * a.shading, rtol=1e-5, atol=1e-6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), extra=st.floats(0.0, 1.0))
def test_exact_more_absorption_never_brightens(seed, extra):
    scene = random_scene(seed, (9, 11), 2)
    rng = np.random.default_rng(seed)
    more = scene.absorption + extra * rng.random(scene.absorption.shape).astype(np.float32) * (1 - scene.absorption)
    denser = scene.replace(absorption=np.clip(more, 0, 1))
    a = wm.propagate(scene, method="exact", device=DEVICE).shading
    b = wm.propagate(denser, method="exact", device=DEVICE).shading
    assert np.all(b <= a * (1 + 1e-6) + 1e-7)


def test_falloff():
    scene = wm.Scene(np.zeros((1, 9, 3), np.float32), [wm.PointLight((0.5, 0.5), falloff="inverse_square")])
    res = wm.propagate(scene, device=DEVICE)
    r = np.maximum(np.arange(9, dtype=float), 0.5)
    np.testing.assert_allclose(res.shading[0, :, 0], 1 / r**2, rtol=1e-6)
    scene = scene.replace(lights=[wm.PointLight((0.5, 0.5), falloff="inverse")])
    np.testing.assert_allclose(wm.propagate(scene, device=DEVICE).shading[0, :, 0], 1 / r, rtol=1e-6)


def test_same_input_same_output():
    scene = random_scene(11, (30, 30), 4)
    a = wm.propagate(scene, device=DEVICE)
    b = wm.propagate(scene, device=DEVICE)
    np.testing.assert_array_equal(a.shading, b.shading)


def test_warp_array_input():
    import warp as wp

    grid = np.full((8, 8, 3), 0.1, np.float32)
    scene = wm.Scene(wp.array(grid, dtype=wp.float32, device=DEVICE), [wm.PointLight((1.5, 1.5))])
    np.testing.assert_array_equal(scene.absorption, grid)
    res = wm.propagate(scene, device=DEVICE)
    assert res.device_shading.shape == (64,)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(method="raytrace"), "method"),
        (dict(combine="max"), "combine"),
        (dict(method="exact", samples=0), "samples"),
        (dict(method="bresenham", samples=4), "samples"),
    ],
)
def test_bad_settings(kwargs, match):
    scene = wm.Scene(np.zeros((4, 4, 3), np.float32), [wm.PointLight((1, 1))])
    with pytest.raises(ValueError, match=match):
        wm.propagate(scene, device=DEVICE, **kwargs)


@pytest.mark.parametrize(
    "absorption, lights, match",
    [
        (np.zeros((4, 4), np.float32), [wm.PointLight((1, 1))], "shape"),
        (np.zeros((4, 4, 4, 4, 3), np.float32), [wm.PointLight((1, 1))], "shape"),
        (np.full((4, 4, 3), 1.5, np.float32), [wm.PointLight((1, 1))], r"\[0, 1\]"),
        (np.full((4, 4, 3), -0.1, np.float32), [wm.PointLight((1, 1))], r"\[0, 1\]"),
        (np.full((4, 4, 3), np.nan, np.float32), [wm.PointLight((1, 1))], "finite"),
        (np.zeros((4, 4, 3), np.float32), [], "at least one"),
        (np.zeros((4, 4, 3), np.float32), [wm.PointLight((4.0, 1.0))], "outside the grid"),
        (np.zeros((4, 4, 3), np.float32), [wm.PointLight((1.0, -0.5))], "outside the grid"),
        (np.zeros((4, 4, 3), np.float32), [wm.PointLight((1.0, 1.0, 1.0))], "3 components"),
    ],
)
def test_bad_scene(absorption, lights, match):
    with pytest.raises(ValueError, match=match):
        wm.Scene(absorption, lights)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(position=(1, 2), color=(1, 1)), ValueError, "color"),
        (dict(position=(1, 2), color=(1, -1, 1)), ValueError, "color"),
        (dict(position=(1, 2), intensity=-1.0), ValueError, "intensity"),
        (dict(position=(1, 2), intensity="bright"), TypeError, "intensity"),
        (dict(position=(1, 2), falloff="cubic"), ValueError, "falloff"),
        (dict(position=(1,)), ValueError, "position"),
        (dict(position=(1, float("inf"))), ValueError, "position"),
    ],
)
def test_bad_light(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        wm.PointLight(**kwargs)


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_lights_in_batches_give_the_combined_shading(method, monkeypatch):
    import sys

    wmp = sys.modules["warp_mas.propagate"]  # the module, not the function of the same name

    scene = random_scene(5, (9, 10, 11), 7)
    full = wm.propagate(scene, method=method, device=DEVICE)
    # a budget that fits three lights' blackboards: batches of 3, 3 and 1
    budget = 3 * scene.absorption[..., 0].size * (3 * 8 + 4 + 3 * 4)
    monkeypatch.setattr(wmp, "BATCH_BYTES", budget)
    combined = wm.propagate(scene, method=method, device=DEVICE, per_light=False)
    assert combined.per_light is None and combined.blackboard is None
    # the lights' sum is fixed point: batches add up to the one-launch shading bit for bit
    np.testing.assert_array_equal(combined.shading, full.shading)
    assert combined.stats["work"] == full.stats["work"]


@pytest.mark.parametrize("combine", ["mean", "sum"])
def test_combined_shading_does_not_depend_on_the_order_of_the_lights(combine):
    """The lights' fixed-point sum is exact, so no order of the lights can round it differently
    (what lets batches of lights on other devices or workers add up to the same shading; a
    float64 sum rounded to float32 differs only now and then, too rarely for a test to see)."""
    scene = random_scene(8, (7, 9, 10), 9)
    order = np.random.default_rng(3).permutation(len(scene.lights))
    shuffled = scene.replace(lights=[scene.lights[i] for i in order])
    a = wm.propagate(scene, method="exact", combine=combine, device=DEVICE)
    b = wm.propagate(shuffled, method="exact", combine=combine, device=DEVICE)
    np.testing.assert_array_equal(a.shading, b.shading)
    np.testing.assert_array_equal(a.per_light[order], b.per_light)
    # and it is the float64 sum of the per-light values to float32 rounding
    expected = a.per_light.astype(np.float64).sum(axis=0) / (len(order) if combine == "mean" else 1)
    np.testing.assert_allclose(a.shading, expected, rtol=2e-7, atol=1e-12)


@pytest.mark.skipif(not GPUS, reason="no CUDA device")
@pytest.mark.parametrize("gpu", GPUS)
def test_same_result_on_every_device(gpu):
    """Fixed-point records make Bresenham bit-identical across devices; the exact march's sums
    may round differently (fused multiply-adds on the GPU)."""
    scene = random_scene(21, (10, 12, 14), 3)
    cpu = wm.propagate(scene, method="bresenham", device="cpu")
    other = wm.propagate(scene, method="bresenham", device=gpu)
    np.testing.assert_array_equal(other.blackboard.records.numpy(), cpu.blackboard.records.numpy())
    np.testing.assert_allclose(other.shading, cpu.shading, rtol=1e-6, atol=1e-7)  # FMA in the reduction
    cpu = wm.propagate(scene, method="exact", samples=4, device="cpu")
    other = wm.propagate(scene, method="exact", samples=4, device=gpu)
    np.testing.assert_allclose(other.shading, cpu.shading, rtol=1e-5, atol=1e-6)


def test_grids_beyond_32_bit_cell_indices_are_refused(monkeypatch):
    import warp_mas.scene as scene_module

    monkeypatch.setattr(scene_module, "MAX_CELLS", 63)
    wm.Scene(np.zeros((7, 9, 3), np.float32), [wm.PointLight((1, 1))])
    with pytest.raises(ValueError, match="64 cells"):
        wm.Scene(np.zeros((8, 8, 3), np.float32), [wm.PointLight((1, 1))])


def test_one_light_shares_its_buffer_and_two_lights_do_not():
    one = wm.propagate(random_scene(2, (6, 7), 1), device=DEVICE)
    assert one.device_per_light.ptr == one.device_shading.ptr
    if DEVICE == "cpu":  # host results are views of the device arrays
        assert np.shares_memory(one.per_light, one.shading)
    np.testing.assert_array_equal(one.per_light[0], one.shading)
    two = wm.propagate(random_scene(2, (6, 7), 2), device=DEVICE)
    assert two.device_per_light.ptr != two.device_shading.ptr
    summed = wm.propagate(random_scene(2, (6, 7), 1), combine="sum", device=DEVICE)
    np.testing.assert_array_equal(summed.per_light[0], summed.shading)


@pytest.mark.parametrize("combine", ["mean", "sum"])
def test_the_fixed_point_sum_of_the_brightest_lights_does_not_overflow(combine):
    """40 lights of intensity 1e6 in one cell, inverse-square falloff: each gives that cell its
    largest possible value, 4e6 (the distance is clamped at half a cell), and their sum is the
    bound ``combine_constants`` scales to; a smaller bound would wrap the int64 sums around."""
    a = np.zeros((5, 6, 3), np.float32)
    lights = [wm.PointLight(position=(2.5, 3.5), intensity=1e6, color=(1.0, 0.5, 0.25), falloff="inverse_square")
              for _ in range(40)]
    result = wm.propagate(wm.Scene(a, lights), method="exact", combine=combine, device=DEVICE)
    expected = np.float32(4e6) * np.array([1.0, 0.5, 0.25], np.float32) * (40 if combine == "sum" else 1)
    np.testing.assert_allclose(result.shading[2, 3], expected, rtol=1e-7)
    np.testing.assert_allclose(result.shading, result.per_light.astype(np.float64).sum(0)
                               / (40 if combine == "mean" else 1), rtol=1e-7)
