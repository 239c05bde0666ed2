"""The CPU's strip-mined Bresenham deposit (``bresenham_deposit_strips``) against the one ray
per launch index deposit (``bresenham_deposit``, the GPU's kernel, run here on the CPU) and the
NumPy baseline: the same records and work counts, bit for bit, for any number of rays per
launch index, with rays long enough for many turns of ``STRIP_STEPS``, rays that run out of
energy on opaque cells, several lights and the split planes of the CPU threads."""

import numpy as np
import pytest
import warp as wp

import warp_mas as wm
from warp_mas.deposit import deposit_launch
from warp_mas.device_scene import DeviceScene
from warp_mas.kernels import bresenham as kb
from warp_mas.numpy_baseline import bresenham_blackboard
from warp_mas.orthants import NO_SPLIT, candidate_splits, spill_size


def long_ray_scene(shape, seed=3):
    rng = np.random.default_rng(seed)
    a = np.where(rng.random(shape + (1,)) < 0.02, rng.random(shape + (3,)), 0.0).astype(np.float32)
    a[rng.random(shape) < 0.004] = 1.0  # opaque cells: rays whose energy runs out midway
    lights = [wm.PointLight(tuple(0.3 * n for n in shape)), wm.PointLight(tuple(0.8 * n for n in shape))]
    return wm.Scene(a, lights)


def cast(ds, kernel_args):
    kernel, dim, inputs, outputs, _sliced = kernel_args
    wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device="cpu")


def buffers(ds, axes):
    records = wp.zeros((ds.n_lights, ds.n_cells), dtype=kb.vec4l, device="cpu")
    spill = wp.zeros((ds.n_lights, spill_size(ds.shape3)), dtype=kb.vec4l, device="cpu") if any(axes) else records
    steps = wp.zeros((ds.n_lights, ds.n_rays), dtype=wp.int32, device="cpu")
    return records, spill, steps


@pytest.mark.parametrize("shape", [(300, 70), (20, 90, 25)])
@pytest.mark.parametrize("group", [1, 7, kb.STRIP_RAYS])
@pytest.mark.parametrize("split", [False, True])
def test_strips_write_the_records_of_one_ray_per_launch_index(shape, group, split):
    scene = long_ray_scene(shape)
    ds = DeviceScene(scene, "cpu", threads=1)
    axes = candidate_splits(ds.shape3)[0] if split else NO_SPLIT
    ids = wp.array(np.arange(ds.n_rays, dtype=np.int32)[::-1].copy(), dtype=wp.int32, device="cpu")
    strips = buffers(ds, axes)
    launch = deposit_launch(ds.absorption, ds.shape_vec, ds.light_cells, ds.ray_ends, ids, 1, axes, *strips,
                            group=group)
    assert launch[0] is kb.bresenham_deposit_strips
    cast(ds, launch)
    one = buffers(ds, axes)
    cast(ds, (kb.bresenham_deposit, (ds.n_lights, ds.n_rays),
              [ds.absorption, ds.shape_vec, ds.light_cells, ds.ray_ends, ids, wp.int64(1), wp.vec3i(*axes)],
              list(one), None))
    for a, b in zip(strips, one):
        np.testing.assert_array_equal(a.numpy(), b.numpy())
    if not split:  # and both are the NumPy baseline's (counts and work exact, sums to float32)
        tsum, count, steps = bresenham_blackboard(scene.absorption, scene.light_positions, np.float32)
        records = strips[0].numpy().reshape(count.shape + (4,))
        np.testing.assert_array_equal(records[..., 3], count)
        np.testing.assert_allclose(records[..., :3] / 2.0**40, tsum, rtol=1e-6, atol=1e-9)
        assert strips[2].numpy().sum() == steps
        full = sum(int((np.abs(ds.ray_ends_np - lc).max(axis=1) + 1).sum()) for lc in ds.light_cells_np)
        assert steps < full  # some rays ran out of energy


def test_taking_rays_back_out_in_strips_leaves_zero_records():
    scene = long_ray_scene((120, 90))
    ds = DeviceScene(scene, "cpu", threads=1)
    records, _, steps = buffers(ds, NO_SPLIT)
    for sign in (1, -1):
        cast(ds, deposit_launch(ds.absorption, ds.shape_vec, ds.light_cells, ds.ray_ends, ds.all_rays, sign,
                                NO_SPLIT, records, records, steps))
        assert records.numpy().any() == (sign == 1)
