"""Memory estimates: requests that cannot fit are refused before anything is allocated, with an
error naming the setting and the way out. ``WARP_MAS_MEMORY_LIMIT`` fixes what is "available"
so that the outcomes do not depend on the machine running the tests."""

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.memory import (BYTES_PER_CELL, BYTES_PER_CELL_LIGHT, InsufficientMemoryError, available_bytes,
                             format_bytes, propagation_bytes, require)

from devices import DEVICE


@pytest.fixture
def limit(monkeypatch):
    """Make ``WARP_MAS_MEMORY_LIMIT`` alone decide (the host is said to have 1 PiB free)."""
    import warp_mas.memory as memory

    monkeypatch.setattr(memory, "_host_available", lambda: 2**50)

    def set_limit(text):
        monkeypatch.setenv("WARP_MAS_MEMORY_LIMIT", text)
    return set_limit


def test_the_limit_caps_what_is_available(limit):
    limit("2G")
    assert available_bytes("cpu") == 2 * 2**30
    limit("1.5M")
    assert available_bytes("cpu") == int(1.5 * 2**20)
    limit("lots")
    with pytest.raises(ValueError, match="WARP_MAS_MEMORY_LIMIT.*lots"):
        available_bytes("cpu")


def test_host_memory_is_found(monkeypatch):
    monkeypatch.delenv("WARP_MAS_MEMORY_LIMIT", raising=False)
    found = available_bytes("cpu")
    assert found is None or found > 2**20


def test_require_names_the_setting_the_sizes_and_the_way_out(limit):
    limit("1G")
    assert require(2**29, "half a gigabyte", "never mind") == 2**29
    with pytest.raises(InsufficientMemoryError) as info:
        require(3 * 2**30, "Camera.size = (1, 2)", "use a smaller Camera.size")
    err = info.value
    assert isinstance(err, MemoryError) and isinstance(err, ValueError)
    assert err.needed == 3 * 2**30 and err.available == 2**30
    assert str(err) == ("Camera.size = (1, 2) needs about 3.0 GiB, more than the 1.0 GiB available on the host; "
                        "use a smaller Camera.size")


def test_format_bytes():
    assert [format_bytes(n) for n in (512, 1536, 3 * 2**30, 116 * 2**40)] == ["512 B", "1.5 KiB", "3.0 GiB",
                                                                           "116.0 TiB"]


def test_propagation_estimate_grows_with_lights_only_when_they_are_kept():
    cells = 64**3
    assert propagation_bytes(cells, 4000) == 4000 * cells * BYTES_PER_CELL_LIGHT + cells * BYTES_PER_CELL
    batched = propagation_bytes(cells, 4000, per_light=False)
    assert batched < 2 * 2**30 < propagation_bytes(cells, 4000)
    assert batched == propagation_bytes(cells, 40000, per_light=False)  # batches: independent of the count


def scene_with_lights(n, shape=(64, 64, 64)):
    grid = np.zeros(shape + (3,), np.float32)
    return wm.Scene(grid, [wm.PointLight((1.5 + k % 60, 1.5, 1.5)) for k in range(n)])


def test_many_lights_are_refused_before_allocating_and_per_light_false_is_offered(limit):
    from warp_mas.propagate import check_memory

    limit("4G")
    scene = scene_with_lights(4000)
    with pytest.raises(InsufficientMemoryError, match=r"4000 light.*64x64x64.*per_light=False.*fewer lights"):
        wm.propagate(scene, device=DEVICE)
    assert check_memory(scene, per_light=False, device=DEVICE) < 4 * 2**30  # the way out fits


def test_one_light_on_the_largest_file_grid_fits_where_its_estimate_does(limit):
    from warp_mas.propagate import check_memory

    cells = 512**3
    scene_like = type("S", (), {"shape": (512, 512, 512), "lights": [None]})()
    limit("16G")
    needed = check_memory(scene_like, per_light=True, device="cpu")
    assert needed == cells * (BYTES_PER_CELL_LIGHT + BYTES_PER_CELL) < 16 * 2**30  # about 11 GiB with its 4 GiB blackboard
    limit("8G")
    with pytest.raises(InsufficientMemoryError, match="smaller grid"):
        check_memory(scene_like, per_light=True, device="cpu")


def test_blackboards_check_their_size(limit):
    from warp_mas.blackboard import Blackboard

    limit("64M")
    with pytest.raises(InsufficientMemoryError, match=r"blackboard of 100000 light\(s\) x 2097152 cells"):
        Blackboard(100000, (128, 128, 128), DEVICE)
    assert Blackboard(2, (8, 8), DEVICE).nbytes == 2 * 64 * 32


def test_a_broadcast_grid_is_checked_before_it_is_copied(limit):
    light = [wm.PointLight((1.5, 1.5, 1.5))]
    with pytest.raises(ValueError, match="8589934592 cells.*32-bit"):
        wm.Scene(np.broadcast_to(np.zeros(3, np.float32), (2048, 2048, 2048, 3)), light)
    limit("64M")
    with pytest.raises(InsufficientMemoryError, match=r"Scene.absorption of shape \(512, 512, 512, 3\)"):
        wm.Scene(np.broadcast_to(np.zeros(3, np.float32), (512, 512, 512, 3)), light)


def test_huge_camera_views_are_refused(limit):
    scene = scene_with_lights(1, (8, 8, 8))
    result = wm.propagate(scene, device=DEVICE)
    camera = wm.Camera(position=(20.0, 20.0, 20.0), look_at=(4.0, 4.0, 4.0), size=(100000, 100000))
    limit("16G")
    with pytest.raises(InsufficientMemoryError, match=r"Camera.size = \(100000, 100000\).*smaller Camera.size"):
        wm.render_view(scene, result, camera, device=DEVICE)


def test_read_nvdb_checks_the_shape_it_is_asked_for(tmp_path, limit):
    scene = scene_with_lights(1, (4, 5, 6))
    path = wm.write_nvdb(tmp_path / "v.nvdb", wm.propagate(scene, device=DEVICE))
    limit("1G")
    with pytest.raises(InsufficientMemoryError, match=r"read_nvdb with shape = \(100000, 100000, 100\)"):
        wm.read_nvdb(path, (100000, 100000, 100), device=DEVICE)
    assert wm.read_nvdb(path, (4, 5, 6), device=DEVICE).shape == (4, 5, 6, 3)


def test_lights_none_and_a_bad_progress_are_refused_up_front():
    with pytest.raises(TypeError, match="lights must be a PointLight or a sequence.*None"):
        wm.Scene(np.zeros((4, 4, 3), np.float32), None)
    scene = wm.Scene(np.zeros((4, 4, 3), np.float32), [wm.PointLight((1.5, 1.5))])
    with pytest.raises(TypeError, match="progress.*5"):
        wm.propagate(scene, device=DEVICE, progress=5)


def test_on_a_gpu_the_results_copied_to_the_host_are_checked_too(monkeypatch):
    import warp_mas.memory as memory
    from warp_mas.propagate import check_memory

    monkeypatch.delenv("WARP_MAS_MEMORY_LIMIT", raising=False)
    monkeypatch.setattr(memory, "_device_available", lambda device: 2**40)  # a device with 1 TiB free
    monkeypatch.setattr(memory, "_host_available", lambda: 10 * 2**20)     # a host with 10 MiB
    scene = scene_with_lights(4)
    with pytest.raises(InsufficientMemoryError, match="results, copied to the host.*on the host"):
        check_memory(scene, per_light=True, device="cuda:0")
    assert check_memory(scene, per_light=False, device="cuda:0") > 0  # only the combined shading comes back


def test_the_incremental_propagator_checks_before_allocating(limit):
    limit("64M")
    with pytest.raises(InsufficientMemoryError, match="Propagator: 4000 light.*fewer lights"):
        wm.Propagator(scene_with_lights(4000), device=DEVICE)
