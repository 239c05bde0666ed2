"""CPU threads (``warp_mas.threads``, ``warp_mas.orthants``): the same bits for every thread
count, and the thread count checked and taken from where the docs say.

Every comparison is between runs of the same input with 1, 2 and 3 threads, which must agree
bit for bit: a piece of a launch that is lost, done twice, shifted, or summed in an order that
depends on the thread count shows up as a difference. That the one-thread results are right is
what the rest of the suite checks (reference agents, analytic answers, finite differences).
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import warp_mas as wm
from warp_mas import host_buffers
from warp_mas import threads as th
from warp_mas.cli import main as cli_main
from warp_mas.device_scene import DeviceScene
from warp_mas import incremental
from warp_mas.incremental import Propagator
from warp_mas.kernels import bresenham as kb
from warp_mas.objects import Box, Disk, Sphere, rasterize
from warp_mas.orthants import (_reduce_planes, candidate_splits, choose_split, makespan, spill_parts, spill_size, tasks,
                               tasks_of_all_rays)

from devices import DEVICE


#: The grains the library runs with (the fixture below replaces them in every test here).
REAL_GRAIN = dict(th.GRAIN)


@pytest.fixture(autouse=True)
def split_everything(monkeypatch):
    """The scenes here are small: split every launch as if it were large (``GRAIN``), so that
    these tests check the splits themselves."""
    monkeypatch.setattr(th, "GRAIN", {kind: 1 for kind in th.GRAIN})

THREADS = (1, 2, 3)
MATERIALS = [(1.0, 1.0, 1.0), (0.4, 0.4, 0.4), (0.9, 0.3, 0.05), (0.05, 0.6, 0.6)]


def scene_2d(lights) -> wm.Scene:
    shape = (45, 52)
    objects = [Box(min=(14, 6), max=(18, 26), material=MATERIALS[1]),
               Disk(center=(26.3, 30.2), radius=4.6, material=MATERIALS[0]),
               Box(min=(32, 8), max=(35, 44), material=MATERIALS[2]),
               Disk(center=(10.5, 38.0), radius=3.2, material=MATERIALS[3])]
    return wm.Scene(absorption=rasterize(objects, shape), lights=[wm.PointLight(position=p) for p in lights],
                    objects=objects)


def scene_3d(lights) -> wm.Scene:
    shape = (18, 21, 23)
    objects = [Box(min=(0, 0, 0), max=(2, 21, 23)),
               Sphere(center=(7.0, 8.2, 7.5), radius=3.6, material=MATERIALS[2]),
               Box(min=(2, 13, 14), max=(11, 16, 17), material=MATERIALS[3])]
    return wm.Scene(absorption=rasterize(objects, shape), lights=[wm.PointLight(position=p) for p in lights],
                    objects=objects)


# light sets: one in the middle (every orthant busy), one in a corner (one orthant), two lights
# (fewer than 3 threads: split by orthant), four (split by light at 2 threads)
LIGHTS_2D = {"middle": [(22.4, 25.7)], "corner": [(0.5, 51.2)], "two": [(2.5, 24.5), (30.2, 3.7)],
             "four": [(2.5, 24.5), (30.2, 3.7), (40.1, 40.1), (20.5, 20.5)]}
LIGHTS_3D = {"middle": [(9.3, 10.6, 11.2)], "two": [(16.5, 10.2, 11.5), (3.2, 3.5, 18.5)],
             "four": [(16.5, 10.2, 11.5), (3.2, 3.5, 18.5), (9.0, 19.5, 2.5), (12.2, 12.2, 12.2)]}


def cases():
    for name, lights in LIGHTS_2D.items():
        yield pytest.param(scene_2d, lights, id=f"2d-{name}")
    for name, lights in LIGHTS_3D.items():
        yield pytest.param(scene_3d, lights, id=f"3d-{name}")


def assert_same_result(a, b):
    np.testing.assert_array_equal(a.shading, b.shading)
    if a.per_light is not None:
        np.testing.assert_array_equal(a.per_light, b.per_light)
        np.testing.assert_array_equal(a.blackboard.records.numpy(), b.blackboard.records.numpy())
    assert a.stats["work"] == b.stats["work"]


@pytest.mark.parametrize("method", ["bresenham", "exact"])
@pytest.mark.parametrize("make, lights", list(cases()))
def test_propagate_is_bit_identical_for_every_thread_count(make, lights, method):
    scene = make(lights)
    results = [wm.propagate(scene, method, device=DEVICE, threads=t) for t in THREADS]
    for other in results[1:]:
        assert_same_result(results[0], other)
    assert results[0].shading.any()


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_batched_lights_are_bit_identical_for_every_thread_count(method):
    scene = scene_2d(LIGHTS_2D["four"])
    results = [wm.propagate(scene, method, device=DEVICE, per_light=False, threads=t) for t in THREADS]
    for other in results[1:]:
        assert_same_result(results[0], other)


@pytest.mark.parametrize("split", [0, 1, 2])
@pytest.mark.parametrize("make, lights", list(cases()))
def test_orthant_groups_share_only_the_light_planes(make, lights, split):
    """Cast every (light, group) task alone, for each split: no two tasks write the same record
    (outside the spill), nothing on the light's planes goes to the records, and the spill put
    back gives the unsplit cast. This is what lets threads cast them at once without racing
    (a race would only show now and then)."""
    scene = make(lights)
    splits = candidate_splits(DeviceScene(scene, DEVICE, threads=1).shape3)
    if split >= len(splits):
        pytest.skip("no such split in 2D")
    assert_groups_write_apart(scene, splits[split])


def assert_groups_write_apart(scene, axes):
    """Cast every (light, group) task of the split ``axes`` alone: no two write the same record,
    nothing on a flagged light plane goes to the records, and each task's spill put back gives
    its rays cast without a split."""
    ds = DeviceScene(scene, DEVICE, threads=1)
    work = tasks(ds.light_cells_np, ds.ray_ends_np, np.arange(ds.n_rays, dtype=np.int32), axes)
    assert sum(len(ids) for _w, _l, ids in work) == ds.n_lights * ds.n_rays
    cached = tasks_of_all_rays(scene.shape, ds.light_cells_np, axes)  # what a full cast uses
    assert [(w, l) for w, l, _ in cached] == [(w, l) for w, l, _ in work]
    assert all(np.array_equal(a[2], b[2]) for a, b in zip(cached, work))
    owner = np.full((ds.n_lights, ds.n_cells), -1)
    for k, (_w, l, ids) in enumerate(work):
        records = wp.zeros((1, ds.n_cells), dtype=kb.vec4l, device=DEVICE)
        spill = wp.zeros((1, spill_size(ds.shape3)), dtype=kb.vec4l, device=DEVICE)
        wp.launch(kb.bresenham_deposit, dim=(1, len(ids)),
                  inputs=[ds.absorption, ds.shape_vec, ds.light_cells[l:l + 1], ds.ray_ends,
                          wp.array(ids, dtype=wp.int32, device=DEVICE), wp.int64(1), wp.vec3i(*axes)],
                  outputs=[records, spill, wp.zeros((1, ds.n_rays), dtype=wp.int32, device=DEVICE)], device=DEVICE)
        home = ds.light_cells_np[l]
        cells = np.stack(np.unravel_index(np.arange(ds.n_cells), ds.shape3), axis=1)
        on_plane = np.any((cells == home) & np.array(axes, bool), axis=1)
        written = records.numpy()[0, :, 3] != 0
        assert not (written & on_plane).any()
        assert (owner[l][written] == -1).all(), "two groups wrote the same record"
        owner[l][written] = k
        # what was spilled, put back on the planes, completes the cast: with the rest it equals
        # the same rays cast without any split
        plain = wp.zeros((1, ds.n_cells), dtype=kb.vec4l, device=DEVICE)
        wp.launch(kb.bresenham_deposit, dim=(1, len(ids)),
                  inputs=[ds.absorption, ds.shape_vec, ds.light_cells[l:l + 1], ds.ray_ends,
                          wp.array(ids, dtype=wp.int32, device=DEVICE), wp.int64(1), wp.vec3i(0, 0, 0)],
                  outputs=[plain, plain, wp.zeros((1, ds.n_rays), dtype=wp.int32, device=DEVICE)], device=DEVICE)
        merged = records.numpy().copy()
        _reduce_planes(merged, [spill.numpy()], ds.light_cells_np[l:l + 1], ds.shape3, axes)
        np.testing.assert_array_equal(merged, plain.numpy())
        assert not spill.numpy().any()


@pytest.mark.parametrize("method", ["bresenham", "exact"])
@pytest.mark.parametrize("make, lights", [pytest.param(scene_2d, LIGHTS_2D["two"], id="2d"),
                                          pytest.param(scene_3d, LIGHTS_3D["two"][:1], id="3d")])
def test_incremental_frames_are_bit_identical_for_every_thread_count(make, lights, method, monkeypatch):
    monkeypatch.setattr(incremental, "SPLIT_WORK_PER_CELL", 0)  # small frames' updates are split too
    scene = make(lights)
    moves = [(1, (0.0, 2.0)), (0, (1.0, -1.5)), (1, (-2.0, 3.0))] if scene.ndim == 2 else \
        [(1, (0.0, 1.5, -1.0)), (2, (1.0, -2.0, 0.0)), (1, (-1.0, 0.0, 2.5))]
    frames = {}
    for t in THREADS:
        prop = Propagator(scene, method, device=DEVICE, threads=t, memory_cap_bytes=float("inf"))
        out = [prop.run()]
        for index, offset in moves:
            prop.move_object(index, offset)
            out.append(prop.run())
        prop.undo()
        out.append(prop.run())
        frames[t] = out
    assert not any(r.stats["full"] for r in frames[1][1:])  # the frames (and the undo) were incremental
    assert all(r.stats["work"] > 0 for r in frames[1][1:])
    for t in THREADS[1:]:
        for a, b in zip(frames[1], frames[t]):
            assert_same_result(a, b)


GRADIENT_CASES = [pytest.param(scene_2d, LIGHTS_2D["two"], id="2d-two"),
                  pytest.param(scene_2d, LIGHTS_2D["middle"], id="2d-middle"),
                  pytest.param(scene_3d, LIGHTS_3D["middle"], id="3d-middle")]


@pytest.mark.parametrize("method", ["bresenham", "exact"])
@pytest.mark.parametrize("make, lights", GRADIENT_CASES)
def test_gradients_are_bit_identical_for_every_thread_count(make, lights, method):
    scene = make(lights)
    scene = scene.replace(absorption=np.where(scene.absorption == 0, np.float32(0.01), scene.absorption))
    rng = np.random.default_rng(7)
    cot = rng.normal(size=scene.shape + (3,)).astype(np.float32)
    plc = rng.normal(size=(len(lights),) + scene.shape + (3,)).astype(np.float32)
    grads = [wm.vjp(scene, cot, method, device=DEVICE, per_light_cotangent=plc, threads=t) for t in THREADS]
    assert np.abs(grads[0]["absorption"]).max() > 0
    for other in grads[1:]:
        assert set(other) == set(grads[0])
        for key in grads[0]:
            np.testing.assert_array_equal(grads[0][key], other[key], err_msg=key)


def test_camera_view_is_bit_identical_for_every_thread_count():
    scene = scene_3d(LIGHTS_3D["two"])
    result = wm.propagate(scene, device=DEVICE)
    camera = wm.Camera.from_scene(scene).replace(size=(37, 53))
    images = [wm.render_view(scene, result, camera, device=DEVICE, threads=t) for t in THREADS]
    assert images[0].std() > 0
    for other in images[1:]:
        np.testing.assert_array_equal(images[0], other)


def test_interreflection_is_bit_identical_for_every_thread_count():
    """The reflected light's gathers (faces to faces, faces to cells) are split over threads."""
    grid = np.zeros((10, 10, 10, 3), np.float32)
    grid[0] = grid[-1] = grid[:, 0] = grid[:, -1] = grid[:, :, 0] = grid[:, :, -1] = 1.0   # a closed room
    grid[1:5, 3:6, 3:6] = 1.0                                                              # a block
    albedo = np.where(grid == 1.0, np.float32(0.6), np.float32(0.0))
    albedo[:, :, 0] = (0.7, 0.1, 0.1)                                                      # a red wall
    scene = wm.Scene(grid, [wm.PointLight((7.5, 4.5, 6.5), falloff="inverse_square")], albedo=albedo)
    results = [wm.propagate(scene, "exact", device=DEVICE, bounces=2, threads=t) for t in THREADS]
    assert results[0].indirect_shading.any()
    for other in results[1:]:
        np.testing.assert_array_equal(results[0].shading, other.shading)
        np.testing.assert_array_equal(results[0].surface_irradiance, other.surface_irradiance)


# --------------------------------------------------------------------------- the thread count


@pytest.mark.parametrize("bad, error", [(0, ValueError), (-2, ValueError), (1.5, TypeError), (True, TypeError),
                                        ("2", TypeError)])
def test_bad_thread_counts_are_refused_before_any_work(bad, error):
    scene = scene_2d(LIGHTS_2D["middle"])
    calls = [lambda: wm.propagate(scene, device=DEVICE, threads=bad),
             lambda: Propagator(scene, device=DEVICE, threads=bad),
             lambda: wm.vjp(scene, np.ones(scene.shape + (3,), np.float32), device=DEVICE, threads=bad)]
    for call in calls:
        with pytest.raises(error, match="threads"):
            call()
    scene3 = scene_3d(LIGHTS_3D["middle"])
    with pytest.raises(error, match="threads"):
        wm.render_view(scene3, np.zeros(scene3.shape + (3,), np.float32), device=DEVICE, threads=bad)


def test_default_thread_count_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv(th.ENV_THREADS, "3")
    assert th.default_threads() == 3
    assert DeviceScene(scene_2d(LIGHTS_2D["middle"]), DEVICE).threads == 3
    assert DeviceScene(scene_2d(LIGHTS_2D["middle"]), DEVICE, threads=1).threads == 1
    monkeypatch.delenv(th.ENV_THREADS)
    assert th.default_threads() == th.available_cpus() >= 1
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(th.ENV_THREADS, bad)
        with pytest.raises(ValueError, match=th.ENV_THREADS):
            wm.propagate(scene_2d(LIGHTS_2D["middle"]), device=DEVICE)


def test_cli_threads_option(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text('[grid]\nshape = [16, 20]\n[[lights]]\nposition = [2.5, 10.5]\n')
    out = tmp_path / "out"
    assert cli_main(["render", str(scene), "-o", str(out), "--threads", "0"]) == 2
    assert "--threads" in capsys.readouterr().err
    assert not out.exists()
    assert cli_main(["render", str(scene), "-o", str(out), "--threads", "2"]) == 0
    assert (out / "s.exr").is_file()


# --------------------------------------------------------------------------- the helpers


@wp.kernel
def add_squares(values: wp.array(dtype=wp.float32), slot_of: wp.array(dtype=wp.int32),
                out: wp.array(dtype=wp.float32)):
    i = wp.tid()
    wp.atomic_add(out, slot_of[i], values[i] * values[i])


@wp.kernel
def count_slots(values: wp.array(dtype=wp.int64), slot_of: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.int64)):
    i = wp.tid()
    wp.atomic_add(out, slot_of[i], values[i])


def test_parallel_launch_sums_float_scatters_in_a_fixed_order():
    rng = np.random.default_rng(3)
    n = 20000
    values = wp.array(rng.normal(size=n).astype(np.float32) * 1e3, dtype=wp.float32, device="cpu")
    slots = wp.array(rng.integers(0, 7, n).astype(np.int32), dtype=wp.int32, device="cpu")
    outs = []
    for t in THREADS:
        out = wp.zeros(7, dtype=wp.float32, device="cpu")
        th.parallel_launch(add_squares, dim=(n,), inputs=[values, slots], outputs=[out], device="cpu", threads=t,
                           sliced={"values": 0, "slot_of": 0}, partial=("out",), pieces=5)
        outs.append(out.numpy())
    for other in outs[1:]:
        np.testing.assert_array_equal(outs[0], other)
    expected = np.zeros(7)
    np.add.at(expected, slots.numpy(), values.numpy().astype(np.float64) ** 2)
    np.testing.assert_allclose(outs[0], expected, rtol=1e-5)
    with pytest.raises(ValueError, match="pieces"):
        th.parallel_launch(add_squares, dim=(n,), inputs=[values, slots], outputs=[out], device="cpu", threads=2,
                           sliced={"values": 0, "slot_of": 0}, partial=("out",))


def test_parallel_launch_integer_scatter_is_exact_and_leaves_scratch_zero():
    n = 50000
    slots = wp.array((np.arange(n) * 7919 % 1000).astype(np.int32), dtype=wp.int32, device="cpu")
    values = wp.array(np.arange(n, dtype=np.int64) ** 2, dtype=wp.int64, device="cpu")
    expected = np.zeros(1000, np.int64)
    np.add.at(expected, slots.numpy(), values.numpy())
    for t in THREADS:
        out = wp.zeros(1000, dtype=wp.int64, device="cpu")
        th.parallel_launch(count_slots, dim=(n,), inputs=[values, slots], outputs=[out], device="cpu", threads=t,
                           sliced={"values": 0, "slot_of": 0}, partial=("out",))
        np.testing.assert_array_equal(out.numpy(), expected)
    for kept in th._buffers.values():
        for buffer in kept:
            assert not buffer.any()


def test_bounds_cover_the_range_once():
    for n in (0, 1, 5, 17):
        for pieces in (1, 2, 3, 8, 40):
            ranges = th.bounds(n, pieces)
            assert [i for lo, hi in ranges for i in range(lo, hi)] == list(range(n))
            assert len(ranges) == max(1, min(pieces, n))


def test_host_buffers_are_reused_only_once_free():
    shape = (host_buffers.MIN_BYTES // 8 + 1,)
    first = host_buffers.take(shape, np.float64, zero=True)
    first[:] = 5.0
    second = host_buffers.take(shape, np.float64, zero=True)
    assert second is not first and not second.any()  # the first is still held
    del second
    again = host_buffers.take(shape, np.float64, zero=True)
    assert again is not first
    view = first[10:]
    del first
    third = host_buffers.take(shape, np.float64, zero=True)
    assert third.base is None and not np.shares_memory(third, view)  # a view keeps it in use
    del view
    host_buffers.release()
    assert host_buffers.kept_bytes() == 0


def test_concurrent_calls_share_the_pool_safely():
    """Several user threads propagating at once (each splitting its launches) get what they
    would get alone: the pool, the scratch buffers and the reused host arrays are not shared
    between calls."""
    from concurrent.futures import ThreadPoolExecutor

    scenes = [(scene_2d(LIGHTS_2D["middle"]), "bresenham"), (scene_3d(LIGHTS_3D["middle"]), "bresenham"),
              (scene_2d(LIGHTS_2D["two"]), "exact"), (scene_3d(LIGHTS_3D["two"]), "exact")] * 2
    alone = [wm.propagate(s, m, device=DEVICE, threads=1) for s, m in scenes]
    with ThreadPoolExecutor(max_workers=4) as users:
        together = list(users.map(lambda sm: wm.propagate(sm[0], sm[1], device=DEVICE, threads=3), scenes))
    for a, b in zip(alone, together):
        assert_same_result(a, b)


def test_split_choice_weighs_balance_against_the_spill_test():
    scene = scene_3d(LIGHTS_3D["middle"])
    ds = DeviceScene(scene, DEVICE, threads=1)
    assert makespan([5, 4, 3, 3], 2) == 8 and makespan([5, 4, 3, 3], 1) == 15 and makespan([9, 1], 4) == 9
    axes_2, work_2 = choose_split(scene.shape, ds.light_cells_np, 2)
    axes_16, work_16 = choose_split(scene.shape, ds.light_cells_np, 16)
    assert axes_2 == (1, 1, 1)  # a light in the middle: 8 even groups, no diagonals needed
    assert len(work_16) > len(work_2) and axes_16 != (1, 1, 1)


@pytest.mark.parametrize("make, lights", [pytest.param(scene_2d, LIGHTS_2D["corner"], id="2d-corner"),
                                          pytest.param(scene_3d, LIGHTS_3D["middle"], id="3d-middle"),
                                          pytest.param(scene_3d, LIGHTS_3D["two"], id="3d-two")])
def test_many_threads_use_the_diagonals_and_keep_the_bits(make, lights):
    scene = make(lights)
    ds = DeviceScene(scene, DEVICE, threads=1)
    axes, _work = choose_split(scene.shape, ds.light_cells_np, 16)
    assert max(axes) == 2  # this many threads are worth the diagonal spill test
    one = wm.propagate(scene, "bresenham", device=DEVICE, threads=1)
    many = wm.propagate(scene, "bresenham", device=DEVICE, threads=16)
    assert_same_result(one, many)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_reused_host_buffers_are_zeroed_whole_by_several_threads(threads):
    shape = (3, host_buffers.MIN_BYTES // 24 + 7)  # pieces of unequal size
    first = host_buffers.take(shape, np.int64, zero=True)
    first[:] = -1
    address = first.ctypes.data
    del first
    again = host_buffers.take(shape, np.int64, zero=True, threads=threads)
    assert again.ctypes.data == address  # the same memory, handed out again
    assert not again.any()
    again[:] = 7
    host_buffers.fill_zero(again, threads)
    assert not again.any()
    del again
    host_buffers.release()


def test_an_exact_blackboard_left_uninitialised_is_written_whole():
    """Exact mode skips zeroing its blackboard (its gather writes every record): records
    reused from an earlier call, full of other numbers, leave no trace in the result."""
    rng = np.random.default_rng(3)
    a = np.where(rng.random((180, 200, 1)) < 0.2, rng.uniform(0.1, 1.0, (180, 200, 3)), 0.0).astype(np.float32)
    scene = wm.Scene(a, [wm.PointLight((150.0, 170.0), intensity=0.5)])  # a blackboard over MIN_BYTES: reused
    host_buffers.release()
    fresh = wm.propagate(scene, "exact", device="cpu", threads=2)  # np.zeros: calloc'd pages
    fresh_shading, fresh_sum = fresh.shading.copy(), fresh.blackboard.transmittance_sum.copy()
    del fresh
    host_buffers.release()
    junk = host_buffers.take((1, 180 * 200, 4), np.float64, zero=False)
    junk[:] = 7.0
    address = junk.ctypes.data
    del junk
    reused = wm.propagate(scene, "exact", device="cpu", threads=2)
    assert reused.blackboard.records.ptr == address  # the junk was handed out
    np.testing.assert_array_equal(reused.shading, fresh_shading)
    np.testing.assert_array_equal(reused.blackboard.transmittance_sum, fresh_sum)
    del reused
    host_buffers.release()


@pytest.mark.parametrize("shape", [(1, 64), (64, 1), (1, 1), (1, 1, 9), (3, 1, 5)])
def test_grids_thin_along_some_axes_split_and_keep_the_bits(shape):
    """Grids that extend in fewer axes than they have (a row, a column, one cell) still choose
    a split (by the sides of the axes they extend in) and give the one-thread bits."""
    rng = np.random.default_rng(len(shape) * 100 + shape[-1])
    a = np.where(rng.random(shape + (1,)) < 0.3, rng.uniform(0.1, 1.0, shape + (3,)), 0.0).astype(np.float32)
    scene = wm.Scene(a, [wm.PointLight(tuple(0.5 * n for n in shape)), wm.PointLight(tuple(0.2 for _ in shape))])
    one = wm.propagate(scene, device="cpu", threads=1)
    for threads in (2, 3):
        np.testing.assert_array_equal(wm.propagate(scene, device="cpu", threads=threads).shading, one.shading)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), dims=st.sampled_from([2, 3]), split=st.integers(0, 2),
       threads=st.integers(2, 5))
def test_every_split_casts_the_bits_of_the_plain_deposit(seed, dims, split, threads):
    """Random grids, materials and light positions (lights on a cell centre included, where the
    planes and diagonals through it matter most), each candidate split forced: its groups write
    apart, and the threads' cast (orthant tasks, spills, the planes put back) gives the plain
    one-thread deposit's records and ray steps, bit for bit."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(1, 17 if dims == 3 else 33, size=dims))
    kind = rng.integers(0, 4, size=shape)
    a = np.zeros(shape + (3,), np.float32)
    a[kind == 1] = 1.0
    a[kind == 2] = rng.uniform(0.0, 1.0, size=(int((kind == 2).sum()), 3))
    a[rng.random(shape) < 0.6] = 0.0
    position = rng.uniform(0.0, 1.0, dims) * np.array(shape)
    if rng.random() < 0.5:  # on a cell centre: rays along the planes and diagonals through it
        position = np.floor(position) + 0.5
    scene = wm.Scene(a, [wm.PointLight(tuple(float(v) for v in position))])
    plain = wm.propagate(scene, device="cpu", threads=1)
    splits = candidate_splits(DeviceScene(scene, "cpu", threads=1).shape3)
    axes = splits[min(split, len(splits) - 1)]
    assert_groups_write_apart(scene, axes)  # a missed spill would race only now and then
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("warp_mas.orthants.choose_split",
                      lambda grid, cells, _threads: (axes, tasks_of_all_rays(grid, cells, axes)))
        forced = wm.propagate(scene, device="cpu", threads=threads)
    for kept in th._buffers.values():  # the spills are zero again, for the next cast
        for buffer in kept:
            assert not buffer.any()
    np.testing.assert_array_equal(forced.blackboard.records.numpy(), plain.blackboard.records.numpy())
    assert forced.stats["work"] == plain.stats["work"]
    np.testing.assert_array_equal(forced.shading, plain.shading)


def test_the_spill_parts_are_the_flagged_planes_and_diagonals_only():
    """What the threads' spills are summed over: a 2D split (y and x flagged) two rows of cells,
    not the z "plane" of a one-cell-thick grid, which is the whole grid (summing it doubled a
    two-thread 2D cast); in 3D each flagged plane, then the diagonals of the flagged pairs."""
    assert spill_parts((1, 30, 40), (0, 1, 1)) == [(1200, 1240), (1240, 1270)]
    n0, n1, n2 = 5, 6, 7
    planes = n1 * n2 + n0 * n2 + n0 * n1
    assert spill_parts((n0, n1, n2), (1, 0, 1)) == [(0, n1 * n2), (n1 * n2 + n0 * n2, planes)]
    every = spill_parts((n0, n1, n2), (2, 2, 2))
    assert every[:3] == [(0, n1 * n2), (n1 * n2, n1 * n2 + n0 * n2), (n1 * n2 + n0 * n2, planes)]
    assert every[-1][1] == spill_size((n0, n1, n2)) and len(every) == 6
    assert spill_parts((n0, n1, n2), (2, 1, 2))[-1] == (planes + 2 * n0 * n2, planes + 2 * n0 * n2 + 2 * n0 * n1)


def test_small_launches_stay_on_fewer_threads():
    """``threads_for``: a thread more per grain of work, never fewer than one, never more than
    asked. With the grains measured on the 2D room (one light): at 256^2 the cast (1020 rays of
    at most 256 steps), the shading and the blackboard's zeroing stay on one thread, where a
    split made the whole call 1.6x slower; at 512^2 each gets two. Exact segments (and the
    view's pixels): one thread at 64^2, two at 128^2."""
    th.GRAIN = dict(REAL_GRAIN)  # the fixture restores its own afterwards
    for kind, (small, large) in {"ray_steps": (1020 * 256, 2044 * 512), "cells": (256 * 256, 512 * 512),
                                 "bytes": (256 * 256 * 32, 512 * 512 * 32), "segments": (64 * 64, 128 * 128)}.items():
        assert th.threads_for(small, kind, 8) == 1
        assert th.threads_for(large, kind, 2) == 2
        assert th.threads_for(large, kind, 1) == 1
        assert th.threads_for(0, kind, 8) == 1
        assert th.threads_for(100 * large, kind, 8) == 8
