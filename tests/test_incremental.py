"""The incremental propagator (``warp_mas.incremental``): every frame equals a full propagation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

import warp_mas as wm
from warp_mas.blackboard import Blackboard
from warp_mas.device_scene import DeviceScene, absorbing_box
from warp_mas.incremental import Propagator, changed_boxes, dilate, shadow_window
from warp_mas.kernels import affected as ka
from warp_mas.objects import Box, Disk, Sphere, rasterize
from warp_mas.propagate import cast_bresenham, launch_shade, scene_constants

from devices import DEVICE

METHODS = ["bresenham", "exact"]
MATERIALS = [(1.0, 1.0, 1.0), (0.4, 0.4, 0.4), (0.9, 0.3, 0.05), (0.05, 0.6, 0.6), (1.0, 0.2, 0.0)]


def scene_2d(n_lights=2, background=(0.0, 0.0, 0.0)) -> wm.Scene:
    shape = (40, 48)
    objects = [
        Box(min=(14, 6), max=(18, 26), material=MATERIALS[1]),
        Disk(center=(24.3, 30.2), radius=4.6, material=MATERIALS[0]),
        Box(min=(30, 8), max=(33, 40), material=MATERIALS[2]),
        Disk(center=(10.5, 36.0), radius=3.2, material=MATERIALS[3]),
    ]
    lights = [wm.PointLight(position=(2.5, 24.5)), wm.PointLight(position=(6.2, 8.7), color=(1.0, 0.6, 0.3),
                                                                  falloff="inverse")][:n_lights]
    return wm.Scene(absorption=rasterize(objects, shape, background), lights=lights, objects=objects,
                    render={"background": background})


def scene_3d(n_lights=2) -> wm.Scene:
    shape = (18, 20, 22)
    objects = [
        Box(min=(0, 0, 0), max=(2, 20, 22)),
        Sphere(center=(6.0, 8.2, 7.5), radius=3.6, material=MATERIALS[2]),
        Box(min=(2, 13, 14), max=(11, 16, 17), material=MATERIALS[3]),
    ]
    lights = [wm.PointLight(position=(16.5, 10.2, 11.5)),
              wm.PointLight(position=(15.2, 3.5, 18.5), color=(0.4, 0.7, 1.0), falloff="inverse_square")][:n_lights]
    return wm.Scene(absorption=rasterize(objects, shape), lights=lights, objects=objects)


def assert_matches_full(result, prop: Propagator, method: str):
    full = wm.propagate(prop.scene, method, prop.combine, samples=prop.samples, device=DEVICE)
    np.testing.assert_allclose(result.shading, full.shading, atol=1e-5, rtol=0)
    np.testing.assert_allclose(result.per_light, full.per_light, atol=1e-5, rtol=0)
    if method == "bresenham":  # integer sums: exactly the same blackboard
        np.testing.assert_array_equal(result.blackboard.records.numpy(),
                                      full.blackboard.records.numpy())
        np.testing.assert_array_equal(result.blackboard.ray_count, full.blackboard.ray_count)
    return full


# --------------------------------------------------------------------------- geometry helpers


def test_bresenham_closed_form_matches_the_recurrence():
    for n in range(1, 90):
        for d in range(n + 1):
            e, moves = 2 * d - n, 0
            for k in range(n + 1):
                assert (2 * d * k + n - 1) // (2 * n) == moves
                if e > 0:
                    moves += 1
                    e -= 2 * n
                e += 2 * d


@pytest.mark.parametrize("grid", [(9, 13), (5, 6, 7)])
def test_bresenham_closed_form_matches_the_deposit_kernel(grid):
    """The cells the closed form gives are exactly the cells the real kernel deposits into."""
    absorption = np.zeros(grid + (3,), np.float32)
    lights = [wm.PointLight(position=tuple(0.37 * n + 0.21 for n in grid)),
              wm.PointLight(position=tuple(0.5 for _ in grid))]
    scene = wm.Scene(absorption=absorption, lights=lights)
    ds = DeviceScene(scene, DEVICE)
    n_steps = max(grid) + 1
    closed = wp.empty((ds.n_lights * ds.n_rays, n_steps), dtype=wp.int32, device=DEVICE)
    wp.launch(ka.bresenham_cells, dim=(ds.n_lights, ds.n_rays, n_steps),
              inputs=[ds.light_cells, ds.ray_ends, ds.shape_vec], outputs=[closed], device=DEVICE)
    closed = closed.numpy()
    for r in range(ds.n_rays):
        bb = Blackboard(ds.n_lights, ds.grid, DEVICE)
        cast_bresenham(ds, bb, wp.array([r], dtype=wp.int32, device=DEVICE))
        counts = bb.records.numpy()[..., 3]
        for l in range(ds.n_lights):
            cells = closed[l * ds.n_rays + r]
            expected = np.zeros(ds.n_cells, np.int32)
            np.add.at(expected, cells[cells >= 0], 1)
            np.testing.assert_array_equal(counts[l], expected)


def test_changed_boxes_split_at_gaps_and_cover_every_cell():
    cells = np.array([(0, 1, 1), (0, 2, 2), (0, 2, 30), (0, 3, 31), (0, 20, 5)])
    boxes = changed_boxes(cells)
    assert len(boxes) == 3
    for c in cells:
        assert sum(all(lo[i] <= c[i] < hi[i] for i in range(3)) for lo, hi in boxes) == 1
    assert len(changed_boxes(cells, max_boxes=1)) == 1
    assert changed_boxes(np.zeros((0, 3), int)) == []
    # adjacent cells are not split
    assert changed_boxes(np.array([(0, 0, 0), (0, 0, 2)])) == [((0, 0, 0), (1, 1, 3))]


def _segment_meets_box(p, q, lo, hi):
    t0, t1 = 0.0, 1.0
    for i in range(3):
        d = q[i] - p[i]
        if d == 0:
            if p[i] < lo[i] or p[i] > hi[i]:
                return False
            continue
        a, b = (lo[i] - p[i]) / d, (hi[i] - p[i]) / d
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0 <= t1


def test_shadow_window_holds_every_cell_behind_the_box():
    rng = np.random.default_rng(3)
    shape3 = (7, 9, 11)
    centres = np.stack(np.meshgrid(*[np.arange(n) + 0.5 for n in shape3], indexing="ij"), -1).reshape(-1, 3)
    for _ in range(25):
        origin = rng.uniform(0, 1, 3) * shape3
        lo_cell = rng.integers(0, shape3)
        hi_cell = np.minimum(lo_cell + rng.integers(1, 4, 3), shape3)
        lo, hi = dilate([(tuple(lo_cell), tuple(hi_cell))])
        window = shadow_window(origin, lo, hi, shape3)
        hit = [c for c in centres if _segment_meets_box(origin, c, lo[0], hi[0])]
        assert hit
        for c in hit:
            cell = np.floor(c).astype(int)
            assert np.all(cell >= window[0]) and np.all(cell < window[1]), (origin, lo, hi, c, window)


@pytest.mark.parametrize("n_lights", [2, 1])
def test_a_window_shades_as_the_full_pass_and_nothing_else(n_lights):
    """``launch_shade(window=)``, what a frame re-shades: the window's cells get the values of a
    full shading pass, bit for bit, and no other cell is written; with one light also through
    the shared per-light buffer. A wrong box corner, row or span shows as a mismatch inside or a
    write outside."""
    scene = scene_3d()
    scene = wm.Scene(scene.absorption, scene.lights[:n_lights])
    full = wm.propagate(scene, device=DEVICE)
    ds = DeviceScene(scene, DEVICE)
    bb = full.blackboard
    constants = scene_constants(ds, "mean")
    lo, hi = (2, 3, 4), (9, 20, 13)
    shading = wp.zeros(ds.n_cells, dtype=wp.vec3, device=DEVICE)
    per_light = shading.reshape((1, ds.n_cells)) if n_lights == 1 else wp.zeros((n_lights, ds.n_cells), dtype=wp.vec3,
                                                                                  device=DEVICE)
    launch_shade(ds, bb, ds.light_radiance, constants, per_light, shading, window=(lo, hi))
    window = tuple(slice(a, b) for a, b in zip(lo, hi))
    inside = np.zeros(scene.shape, bool)
    inside[window] = True
    got = shading.numpy().reshape(scene.shape + (3,))
    np.testing.assert_array_equal(got[inside], full.shading[inside])
    assert not got[~inside].any()
    got_l = per_light.numpy().reshape((n_lights,) + scene.shape + (3,))
    np.testing.assert_array_equal(got_l[:, inside], full.per_light[:, inside])
    assert not got_l[:, ~inside].any()
    assert full.shading[inside].any()


# --------------------------------------------------------------------------- frames equal full runs


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("make", [scene_2d, scene_3d], ids=["2d", "3d"])
def test_random_moves_equal_full_propagation(method, make):
    rng = np.random.default_rng(11)
    scene = make()
    prop = Propagator(scene, method, device=DEVICE, memory_cap_bytes=math.inf)
    first = prop.run()
    assert first.stats["full"] and first.stats["reason"] == "first"
    assert_matches_full(first, prop, method)
    n = len(scene.objects)
    offsets = np.zeros((n, scene.ndim))
    for frame in range(1, 6):
        for index in rng.choice(n, size=rng.integers(1, 3), replace=False):
            offsets[index] += rng.uniform(-2.5, 2.5, scene.ndim)
            prop.move_object(int(index), offsets[index])
        result = prop.run()
        assert not result.stats["full"], result.stats
        assert_matches_full(result, prop, method)
        moved = [obj.translated(tuple(off)) if np.any(off) else obj for obj, off in zip(scene.objects, offsets)]
        np.testing.assert_array_equal(prop.absorption, rasterize(moved, scene.shape, scene.render.get("background",
                                                                                                      (0, 0, 0))))
        if method == "exact":
            assert prop._box == absorbing_box(prop.absorption)
    assert len(prop.history) == 5


def test_fifty_random_frames_2d_no_drift():
    """50 frames of random edits (boxes of random materials painted and erased): the blackboard
    stays exactly that of a full propagation, frame after frame."""
    rng = np.random.default_rng(2024)
    scene = scene_2d()
    prop = Propagator(scene, "bresenham", device=DEVICE, memory_cap_bytes=math.inf)
    prop.run()
    grid = scene.absorption.copy()
    changed_frames = 0
    for frame in range(50):
        for _ in range(rng.integers(1, 3)):
            y, x = rng.integers(0, 38), rng.integers(0, 46)
            h, w = rng.integers(1, 5, 2)
            material = MATERIALS[rng.integers(len(MATERIALS))] if rng.random() < 0.7 else (0.0, 0.0, 0.0)
            grid[y:y + h, x:x + w] = material
        prop.update(grid)
        result = prop.run()
        assert not result.stats["full"], (frame, result.stats)
        assert_matches_full(result, prop, "bresenham")
        assert prop._count_total == int(result.blackboard.ray_count.sum())
        changed_frames += result.stats["changed_cells"] > 0
    assert len(prop.history) == changed_frames > 40


def test_twenty_random_frames_exact_3d():
    rng = np.random.default_rng(5)
    scene = scene_3d(n_lights=1)
    prop = Propagator(scene, "exact", samples=2, device=DEVICE, memory_cap_bytes=math.inf)
    prop.run()
    for frame in range(20):
        prop.move_object(1, tuple(rng.uniform(-3, 3, 3)))
        result = prop.run()
        assert not result.stats["full"]
        assert_matches_full(result, prop, "exact")


def test_fused_walk_equals_two_casts():
    rng = np.random.default_rng(8)
    scene = scene_2d()
    props = [Propagator(scene, "bresenham", device=DEVICE, memory_cap_bytes=math.inf, fused=f) for f in (True, False)]
    for p in props:
        p.run()
    for frame in range(6):
        offset = tuple(rng.uniform(-3, 3, 2))
        results = []
        for p in props:
            p.move_object(1, offset)
            p.move_object(3, offset[::-1])
            results.append(p.run())
        a, b = results
        assert a.stats["work"] == b.stats["work"] and a.stats["rays"] == b.stats["rays"]
        assert a.stats["steps"] <= a.stats["work"]
        np.testing.assert_array_equal(a.blackboard.records.numpy(),
                                      b.blackboard.records.numpy())
        np.testing.assert_array_equal(a.blackboard.ray_count, b.blackboard.ray_count)
        np.testing.assert_array_equal(a.shading, b.shading)


@pytest.mark.parametrize("method", METHODS)
def test_small_move_does_little_work(method):
    n = 32
    objects = [Box(min=(0, 0, 0), max=(2, n, n)),
               Sphere(center=(6.5, 12.0, 10.0), radius=4.3, material=(0.3, 0.8, 0.8))]
    scene = wm.Scene(absorption=rasterize(objects, (n, n, n)), lights=[wm.PointLight(position=(29.5, 15.5, 17.5))],
                     objects=objects)
    prop = Propagator(scene, method, device=DEVICE)
    full_work = prop.run().stats["work"]
    prop.move_object(1, (0.0, 0.5, 1.0))
    result = prop.run()
    assert not result.stats["full"]
    assert 0 < result.stats["work"] < 0.25 * full_work, (result.stats["work"], full_work)
    assert result.stats["changed_cells"] > 0
    assert result.stats["shaded_cells"] < 0.5 * n ** 3
    assert_matches_full(result, prop, method)


# --------------------------------------------------------------------------- edge cases


@pytest.mark.parametrize("method", METHODS)
def test_object_leaving_the_grid_and_coming_back(method):
    scene = scene_2d()
    prop = Propagator(scene, method, "sum", device=DEVICE, memory_cap_bytes=math.inf)
    prop.run()
    prop.move_object(1, (0.0, 30.0))  # half out through the right edge
    assert_matches_full(prop.run(), prop, method)
    prop.move_object(1, (0.0, 500.0))  # gone
    result = prop.run()
    assert_matches_full(result, prop, method)
    np.testing.assert_array_equal(prop.absorption, rasterize([o for i, o in enumerate(scene.objects) if i != 1],
                                                             scene.shape))
    prop.move_object(1, (0.0, 600.0))  # still gone: nothing changes
    result = prop.run()
    assert result.stats["work"] == 0 and result.stats["changed_cells"] == 0 and not result.stats["full"]
    prop.move_object(1, (0.0, 0.0))  # back home
    assert_matches_full(prop.run(), prop, method)
    np.testing.assert_array_equal(prop.absorption, scene.absorption)


@pytest.mark.parametrize("method", METHODS)
def test_moves_that_change_nothing(method):
    scene = scene_2d()
    prop = Propagator(scene, method, device=DEVICE)
    first = prop.run()
    prop.move_object(0, (0.2, -0.3))  # a box with integer corners: no cell centre crosses an edge
    result = prop.run()
    assert result.stats["work"] == 0 and result.stats["changed_cells"] == 0
    assert not result.stats["full"] and result.stats["reason"] is None
    np.testing.assert_array_equal(result.shading, first.shading)
    result = prop.run()  # nothing pending
    assert result.stats["work"] == 0
    prop.move_object(0, (0.2, -0.3))  # the same absolute offset again
    assert prop.run().stats["work"] == 0
    prop.update(prop.absorption)  # the same grid
    assert prop.run().stats["work"] == 0
    assert prop.history == []
    np.testing.assert_allclose(prop.offsets[0], (0.2, -0.3))


def test_memory_cap_forces_a_full_recompute_and_releases_the_log():
    scene = scene_2d()
    probe = Propagator(scene, "bresenham", device=DEVICE, memory_cap_bytes=math.inf)
    probe.run()
    probe.move_object(1, (1.0, 1.0))
    probe.run()
    held = probe.memory_bytes - sum(r.nbytes for r in probe.history)
    record = probe.history[0].nbytes
    assert record > 0 and probe.memory_breakdown()["change_log"] == record

    cap = held + int(2.5 * record)  # room for about two records
    prop = Propagator(scene, "bresenham", device=DEVICE, memory_cap_bytes=cap)
    prop.run()
    kinds = []
    for frame in range(1, 8):
        prop.move_object(1, (frame * 1.0, frame * 1.0))
        result = prop.run()
        kinds.append(result.stats["reason"])
        assert result.stats["memory_bytes"] <= cap
        assert_matches_full(result, prop, "bresenham")
        if result.stats["full"]:
            assert result.stats["reason"] == "cap"
            assert prop.history == [] and result.stats["log_frames"] == 0
    assert "cap" in kinds and None in kinds, kinds

    every = Propagator(scene, "exact", device=DEVICE, memory_cap_bytes=0)
    every.run()
    every.move_object(1, (1.0, 0.0))
    result = every.run()
    assert result.stats["full"] and result.stats["reason"] == "cap"
    assert_matches_full(result, every, "exact")


def test_default_cap_is_twice_the_state():
    prop = Propagator(scene_2d(), "bresenham", device=DEVICE)
    assert prop.memory_cap_bytes is None
    prop.run()
    assert prop.memory_cap_bytes == 2 * prop.memory_bytes


def test_large_change_is_a_full_frame():
    scene = scene_2d()
    prop = Propagator(scene, "bresenham", device=DEVICE)
    prop.run()
    prop.update(np.full(scene.absorption.shape, 0.3, np.float32))
    result = prop.run()
    assert result.stats["full"] and result.stats["reason"] == "large"
    assert_matches_full(result, prop, "bresenham")


@pytest.mark.parametrize("method", METHODS)
def test_undo_steps_back(method):
    scene = scene_3d()
    prop = Propagator(scene, method, device=DEVICE, memory_cap_bytes=math.inf)
    prop.run()
    prop.move_object(1, (0.0, 2.0, 1.0))
    prop.run()
    grid_1 = prop.absorption
    prop.move_object(1, (0.0, 4.0, 3.0))
    prop.run()
    assert len(prop.history) == 2
    prop.undo()
    result = prop.run()
    assert result.stats["undo"] and not result.stats["full"]
    np.testing.assert_array_equal(prop.absorption, grid_1)
    np.testing.assert_allclose(prop.offsets[1], (0.0, 2.0, 1.0))
    assert_matches_full(result, prop, method)
    prop.undo()
    assert_matches_full(prop.run(), prop, method)
    np.testing.assert_array_equal(prop.absorption, scene.absorption)
    with pytest.raises(ValueError, match="nothing to undo"):
        prop.undo()


def test_recorded_arrays_are_never_written():
    """Arrays a wp.Tape may have recorded keep their values: the one passed to update() and
    the propagator's previous device field."""
    scene = scene_2d()
    prop = Propagator(scene, "bresenham", device=DEVICE)
    prop.run()
    grid = scene.absorption.copy()
    grid[5:9, 5:9] = (0.7, 0.2, 0.1)
    recorded = wp.array(grid.reshape(-1, 3), dtype=wp.vec3, device=DEVICE, requires_grad=True)
    before = recorded.numpy().copy()
    tape = wp.Tape()
    with tape:
        copy = wp.clone(recorded, requires_grad=True)
    field = prop._field
    field_before = field.numpy().copy()
    prop.update(recorded.numpy().reshape(grid.shape))
    assert_matches_full(prop.run(), prop, "bresenham")
    for frame in range(3):
        prop.update(np.roll(grid, frame + 1, axis=1))
        prop.run()
    np.testing.assert_array_equal(recorded.numpy(), before)
    np.testing.assert_array_equal(copy.numpy(), before)
    np.testing.assert_array_equal(field.numpy(), field_before)
    assert prop._field is not field


def test_update_accepts_a_warp_array_and_detaches_objects():
    scene = scene_2d()
    prop = Propagator(scene, "exact", device=DEVICE)
    prop.run()
    grid = scene.absorption.copy()
    grid[20:24, 2:6] = 1.0
    prop.update(wp.array(grid, dtype=wp.float32, device=DEVICE))
    assert_matches_full(prop.run(), prop, "exact")
    with pytest.raises(ValueError, match="unavailable after update"):
        prop.move_object(0, (1.0, 0.0))


def test_invalid_arguments():
    scene = scene_2d()
    array_scene = wm.Scene(absorption=scene.absorption, lights=scene.lights)
    with pytest.raises(ValueError, match="scene.objects is empty"):
        Propagator(array_scene, device=DEVICE).move_object(0, (1.0, 0.0))
    prop = Propagator(scene, device=DEVICE)
    with pytest.raises(ValueError, match="index"):
        prop.move_object(9, (1.0, 0.0))
    with pytest.raises(TypeError, match="index"):
        prop.move_object(1.0, (1.0, 0.0))
    with pytest.raises(ValueError, match="offset"):
        prop.move_object(0, (1.0, 0.0, 2.0))
    with pytest.raises(ValueError, match="offset"):
        prop.move_object(0, (math.nan, 0.0))
    with pytest.raises(ValueError, match="grid shape"):
        prop.update(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="absorption"):
        prop.update(np.full(scene.absorption.shape, 2.0, np.float32))
    with pytest.raises(ValueError, match="memory_cap_bytes"):
        Propagator(scene, device=DEVICE, memory_cap_bytes=-1)
    with pytest.raises(TypeError, match="memory_cap_bytes"):
        Propagator(scene, device=DEVICE, memory_cap_bytes="1GB")
    with pytest.raises(ValueError, match="method"):
        Propagator(scene, "nope", device=DEVICE)
    mismatched = scene.replace(absorption=np.zeros_like(scene.absorption))
    with pytest.raises(ValueError, match="not the rasterisation"):
        Propagator(mismatched, device=DEVICE).move_object(0, (1.0, 0.0))


@pytest.mark.parametrize("method", METHODS)
def test_object_moving_over_a_light(method):
    scene = scene_2d()  # light 0 at (2.5, 24.5); object 3 is a disk at (10.5, 36.0)
    prop = Propagator(scene, method, device=DEVICE, memory_cap_bytes=math.inf)
    prop.run()
    for offset in [(-4.0, -6.0), (-8.0, -11.5), (-7.5, -12.0), (0.0, 0.0)]:
        prop.move_object(3, offset)
        assert_matches_full(prop.run(), prop, method)


def test_count_sum_kernel_both_layouts():
    """The GPU layout of ``sum_counts`` (interleaved) and the CPU one (blocks) give the total."""
    rng = np.random.default_rng(1)
    counts = rng.integers(-5, 1000, size=(3, 10007)).astype(np.int64)
    records = np.zeros((3, 10007, 4), np.int64)
    records[..., 3] = counts
    records[..., :3] = 123  # the sums are not counted
    from warp_mas.kernels.records import vec4l

    array = wp.array(records, dtype=vec4l, device=DEVICE)
    threads = 64
    per_thread = -(-counts.shape[1] // threads)
    for block_stride, item_stride in ((1, threads), (per_thread, 1)):
        total = wp.zeros(1, dtype=wp.int64, device=DEVICE)
        wp.launch(ka.sum_counts, dim=(3, threads), inputs=[array, per_thread, block_stride, item_stride],
                  outputs=[total], device=DEVICE)
        assert int(total.numpy()[0]) == int(counts.sum(dtype=np.int64))
