"""NanoVDB round trips through wp.Volume (CPU)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import warp as wp

import warp_mas as wm
from warp_mas.io import read_nvdb, write_nvdb
from warp_mas.io.nvdb import LUMINANCE_WEIGHTS
from warp_mas.result import Result
from warp_mas.scene import PointLight

from devices import DEVICE


def make_result(shape, seed=0, **fields) -> Result:
    rng = np.random.default_rng(seed)
    shading = (rng.random(tuple(shape) + (3,)) * 20.0).astype(np.float32)
    values = dict(shading=shading, per_light=shading[None].copy(), blackboard=None, method="bresenham",
                  combine="mean", lights=[PointLight(position=tuple(0.5 for _ in shape))],
                  voxel_size=0.25, origin=tuple(float(k) for k in range(len(shape))), name="nvdb")
    values.update(fields)
    return Result(**values)


@pytest.mark.parametrize("codec", ["zip", "none"])
def test_rgb_round_trip(tmp_path, codec):
    shape = (5, 6, 11)  # not multiples of the 8^3 leaf, and not a cube: checks the axis order
    result = make_result(shape)
    path = write_nvdb(tmp_path / "v.nvdb", result, codec=codec, device=DEVICE)
    back = read_nvdb(path, shape, device=DEVICE)
    assert back.shape == shape + (3,) and back.dtype == np.float32
    np.testing.assert_allclose(back, result.shading, rtol=0, atol=0)


def test_luminance_round_trip(tmp_path):
    shape = (4, 9, 3)
    result = make_result(shape, seed=1)
    back = read_nvdb(write_nvdb(tmp_path / "l.nvdb", result, channel="luminance", device=DEVICE), shape,
                     device=DEVICE)
    expected = result.shading.astype(np.float64) @ np.array(LUMINANCE_WEIGHTS)
    assert back.shape == shape
    np.testing.assert_allclose(back, expected, rtol=1e-6)


def test_transform_puts_voxel_centres_on_cell_centres(tmp_path):
    result = make_result((4, 4, 4), voxel_size=0.5, origin=(10.0, 20.0, 30.0))  # (z, y, x)
    path = write_nvdb(tmp_path / "t.nvdb", result, device=DEVICE)
    with open(path, "rb") as handle:
        volume = wp.Volume.load_from_nvdb(handle, device=DEVICE)
    np.testing.assert_allclose(volume.get_voxel_size(), (0.5, 0.5, 0.5))
    np.testing.assert_allclose(np.array(volume.get_grid_info().translation), (30.25, 20.25, 10.25))


def test_2d_result_is_rejected(tmp_path):
    result = make_result((6, 7))
    with pytest.raises(ValueError, match=r"\(6, 7, 3\)"):
        write_nvdb(tmp_path / "x.nvdb", result, device=DEVICE)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("kwargs, match", [
    ({"channel": "alpha"}, "channel"),
    ({"codec": "lz4"}, "codec"),
])
def test_invalid_arguments(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        write_nvdb(tmp_path / "x.nvdb", make_result((2, 2, 2)), device=DEVICE, **kwargs)
    with pytest.raises(ValueError, match="nvdb"):
        write_nvdb(tmp_path / "x.vdb", make_result((2, 2, 2)), device=DEVICE)
    assert os.listdir(tmp_path) == []


def test_blosc_without_package_is_a_clear_error(tmp_path):
    try:
        import blosc  # noqa: F401
    except ImportError:
        with pytest.raises(ModuleNotFoundError, match="blosc"):
            write_nvdb(tmp_path / "b.nvdb", make_result((2, 2, 2)), codec="blosc", device=DEVICE)
        assert os.listdir(tmp_path) == []
    else:
        pytest.skip("blosc is installed")


def test_failed_save_leaves_nothing(tmp_path, monkeypatch):
    def broken_save(self, path, codec="none"):
        with open(path, "wb") as handle:
            handle.write(b"NanoVDB")
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(wp.Volume, "save_to_nvdb", broken_save)
    with pytest.raises(OSError, match="simulated"):
        write_nvdb(tmp_path / "v.nvdb", make_result((2, 3, 4)), device=DEVICE)
    assert os.listdir(tmp_path) == []


def test_read_checks_shape(tmp_path):
    path = write_nvdb(tmp_path / "v.nvdb", make_result((2, 3, 4)), device=DEVICE)
    with pytest.raises(ValueError, match="shape"):
        read_nvdb(path, (2, 3), device=DEVICE)


def _file_grid_name(path) -> str:
    """The first grid's name from the NanoVDB file header, parsed by hand: a 16-byte file header,
    then the grid's 176-byte FileMetaData (``nameSize`` at byte 136), then the name."""
    import struct

    data = open(path, "rb").read()
    (name_size,) = struct.unpack_from("<I", data, 16 + 136)
    return data[16 + 176: 16 + 176 + name_size].rstrip(b"\0").decode()


@pytest.mark.parametrize("channel, codec, name, expected", [
    ("rgb", "zip", None, "shading"),
    ("luminance", "none", None, "luminance"),
    ("rgb", "none", "room shading", "room shading"),
])
def test_grids_have_names(tmp_path, channel, codec, name, expected):
    result = make_result((4, 5, 6))
    path = write_nvdb(tmp_path / "n.nvdb", result, channel=channel, codec=codec, name=name, device=DEVICE)
    assert _file_grid_name(path) == expected
    with open(path, "rb") as handle:
        volume = wp.Volume.load_from_nvdb(handle, device=DEVICE)
    assert volume.get_grid_info().name == expected
    # the name does not disturb the values
    back = read_nvdb(path, (4, 5, 6), device=DEVICE)
    assert back.shape[:3] == (4, 5, 6)


@pytest.mark.parametrize("name", ["", "x" * 256, 3])
def test_bad_grid_name(tmp_path, name):
    with pytest.raises(ValueError, match="name must be"):
        write_nvdb(tmp_path / "n.nvdb", make_result((2, 2, 2)), name=name, device=DEVICE)
    assert not (tmp_path / "n.nvdb").exists()


# ----------------------------------------------------------------------------- damaged files


def _good_nvdb(tmp_path, codec="zip"):
    grid = np.zeros((4, 5, 6, 3), np.float32)
    result = wm.propagate(wm.Scene(grid, [wm.PointLight((1.5, 1.5, 1.5))]), device=DEVICE)
    return wm.write_nvdb(tmp_path / f"good_{codec}.nvdb", result, codec=codec)


@pytest.mark.parametrize("damage", ["empty", "header", "half", "magic", "zip data"])
def test_damaged_nvdb_names_the_file(tmp_path, damage):
    from warp_mas.io.nvdb import NvdbFileError

    data = bytearray(_good_nvdb(tmp_path).read_bytes())
    if damage == "empty":
        data = data[:0]
    elif damage == "header":
        data = data[:12]
    elif damage == "half":
        data = data[: len(data) // 2]
    elif damage == "magic":
        data[0] ^= 0xFF
    else:
        data[len(data) - 40] ^= 0xFF  # inside the compressed grid
    bad = tmp_path / "bad.nvdb"
    bad.write_bytes(bytes(data))
    with pytest.raises(NvdbFileError, match="bad.nvdb: "):
        wm.read_nvdb(bad, (4, 5, 6), device=DEVICE)
