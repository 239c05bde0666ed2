"""OpenEXR round trips, metadata, half clamping, validation and atomic writes."""

from __future__ import annotations

import json
import os

import numpy as np
import OpenEXR
import pytest

import warp_mas
from warp_mas.io import ExrData, atomic_path, atomic_write, read_exr, write_exr
from warp_mas.io.exr import HALF_MAX
from warp_mas.result import Result

from devices import DEVICE
from warp_mas.scene import PointLight


def make_result(shape, n_lights=2, seed=0, **fields) -> Result:
    """A Result with random HDR values (tiny, subnormal and large ones included)."""
    rng = np.random.default_rng(seed)
    per_light = (rng.random((n_lights,) + tuple(shape) + (3,)) * 50.0).astype(np.float32)
    per_light.flat[0] = 1e-40  # subnormal float32
    per_light.flat[1] = 3.0e30
    shading = per_light.mean(axis=0, dtype=np.float32)
    shading.flat[2] = 0.0
    centre = tuple(n / 2 for n in shape)
    lights = [PointLight(position=centre, color=(1.0, 0.5, 0.25), intensity=1.5, falloff="inverse_square")]
    lights += [PointLight(position=tuple(0.5 + k * 0.1 for _ in shape), color=(0.1, 0.2, 0.3),
                          intensity=0.1 * k, falloff="none") for k in range(1, n_lights)]
    values = dict(shading=shading, per_light=per_light, blackboard=None, method="exact", combine="mean",
                  lights=lights, voxel_size=0.1, origin=tuple(0.1 * (k + 1) for k in range(len(shape))),
                  name="unit test scene", samples=4)
    values.update(fields)
    return Result(**values)


def files_in(folder) -> list[str]:
    return sorted(os.listdir(folder)) if os.path.isdir(folder) else []


@pytest.mark.parametrize("shape", [(6, 9), (4, 5, 7)])
@pytest.mark.parametrize("compression", ["zip", "none", "piz"])
def test_round_trip_is_exact(tmp_path, shape, compression):
    result = make_result(shape)
    path = write_exr(tmp_path / "r.exr", result, compression=compression)
    data = read_exr(path)
    assert isinstance(data, ExrData)
    assert data.shape == shape and data.ndim == len(shape)
    assert data.shading.dtype == np.float32 and data.shading.flags.c_contiguous
    np.testing.assert_array_equal(data.shading, result.shading)
    assert data.per_light is not None and data.per_light.dtype == np.float32
    np.testing.assert_array_equal(data.per_light, result.per_light)
    assert data.metadata["compression"] == compression and data.metadata["half"] is False


def test_non_contiguous_input_is_written_right(tmp_path):
    base = make_result((8, 10))
    strided = np.asfortranarray(base.shading)  # the bindings would scramble this unchanged
    result = make_result((8, 10), shading=strided, per_light=base.per_light[:, :, :])
    data = read_exr(write_exr(tmp_path / "f.exr", result))
    np.testing.assert_array_equal(data.shading, base.shading)


def test_special_values_round_trip(tmp_path):
    result = make_result((3, 4))
    result.shading[0, 0] = [np.inf, -np.inf, np.nan]
    data = read_exr(write_exr(tmp_path / "s.exr", result))
    np.testing.assert_array_equal(data.shading, result.shading)  # NaN compared equal to NaN


@pytest.mark.parametrize("shape", [(6, 9), (4, 5, 7)])
def test_every_metadata_field_comes_back(tmp_path, shape):
    result = make_result(shape, n_lights=3)
    meta = read_exr(write_exr(tmp_path / "m.exr", result)).metadata
    assert meta["version"] == warp_mas.__version__
    assert meta["shape"] == shape and meta["ndim"] == len(shape)
    assert meta["method"] == "exact" and meta["combine"] == "mean" and meta["samples"] == 4
    assert meta["voxel_size"] == 0.1  # exact, not the float32 0.10000000149
    assert meta["origin"] == result.origin
    assert meta["name"] == "unit test scene"
    assert meta["n_lights"] == 3
    assert meta["light_positions"] == [light.position for light in result.lights]
    assert meta["light_colors"] == [light.color for light in result.lights]
    assert meta["light_intensities"] == [light.intensity for light in result.lights]
    assert meta["light_falloffs"] == [light.falloff for light in result.lights]
    assert meta["layout"] == ("single" if len(shape) == 2 else "slices")
    data = read_exr(tmp_path / "m.exr")
    assert data.lights == list(result.lights)


def test_default_origin_is_zero(tmp_path):
    result = make_result((4, 4, 4), origin=())
    assert read_exr(write_exr(tmp_path / "o.exr", result)).metadata["origin"] == (0.0, 0.0, 0.0)


def test_without_per_light(tmp_path):
    result = make_result((5, 6), per_light=None)
    data = read_exr(write_exr(tmp_path / "p.exr", result, per_light=False))
    assert data.per_light is None
    np.testing.assert_array_equal(data.shading, result.shading)
    assert data.metadata["n_lights"] == 2


def test_2d_layout_in_plain_openexr(tmp_path):
    result = make_result((6, 9), n_lights=2)
    path = write_exr(tmp_path / "plain.exr", result)
    exr = OpenEXR.File(str(path), separate_channels=True)
    assert len(exr.parts) == 1
    channels = exr.channels()
    expected = {"R", "G", "B", "light000.R", "light000.G", "light000.B", "light001.R", "light001.G", "light001.B"}
    assert set(channels) == expected
    np.testing.assert_array_equal(channels["G"].pixels, result.shading[..., 1])
    np.testing.assert_array_equal(channels["light001.B"].pixels, result.per_light[1, ..., 2])
    header = exr.header()
    assert header["warpmas_method"] == "exact"
    assert json.loads(header["warpmas_light_falloffs"]) == ["inverse_square", "none"]


def test_3d_layout_in_plain_openexr(tmp_path):
    result = make_result((3, 5, 7), n_lights=1)
    path = write_exr(tmp_path / "vol.exr", result)
    exr = OpenEXR.File(str(path))
    assert [p.header["name"] for p in exr.parts] == ["slice0000", "slice0001", "slice0002"]
    for z, part in enumerate(exr.parts):
        assert part.header["warpmas_slice"] == z
        assert part.width() == 7 and part.height() == 5
        np.testing.assert_array_equal(part.channels["RGB"].pixels, result.shading[z])
        np.testing.assert_array_equal(part.channels["light000"].pixels, result.per_light[0, z])


def test_plain_rgb_file_reads_without_metadata(tmp_path):
    img = np.random.default_rng(1).random((4, 6, 3)).astype(np.float32)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"RGB": img}).write(str(tmp_path / "other.exr"))
    data = read_exr(tmp_path / "other.exr")
    np.testing.assert_array_equal(data.shading, img)
    assert data.per_light is None and data.lights == []
    assert data.metadata["layout"] == "single" and data.metadata["compression"] == "zip"


def test_half_clamps_instead_of_inf(tmp_path):
    result = make_result((4, 5, 6))
    result.shading[0, 0, 0] = [1e6, -1e6, np.inf]
    result.per_light[1, 1, 1, 1] = [7e4, 1.0, 2.0]
    path = write_exr(tmp_path / "h.exr", result, half=True)
    part = OpenEXR.File(str(path)).parts[0]
    assert part.channels["RGB"].pixels.dtype == np.float16
    data = read_exr(path)
    assert data.metadata["half"] is True and data.shading.dtype == np.float32
    assert np.all(np.isfinite(data.shading)) and np.all(np.isfinite(data.per_light))
    np.testing.assert_array_equal(data.shading[0, 0, 0], [HALF_MAX, -HALF_MAX, HALF_MAX])
    assert data.per_light[1, 1, 1, 1, 0] == HALF_MAX
    small = np.abs(result.shading) < 1e4
    np.testing.assert_allclose(data.shading[small], result.shading[small], rtol=1e-3, atol=1e-4)


@pytest.mark.parametrize("kwargs, result_fields, match", [
    ({"compression": "lzw"}, {}, "compression"),
    ({"compression": 3}, {}, "compression"),
    ({"half": "yes"}, {}, "half"),
    ({"per_light": 1}, {}, "per_light"),
    ({}, {"shading": np.zeros((4, 5, 2), np.float32)}, r"result.shading.*\(4, 5, 2\)"),
    ({}, {"shading": np.zeros((4,), np.float32)}, "result.shading"),
    ({}, {"per_light": np.zeros((2, 4, 5, 3), np.float32)}, "result.per_light"),
    ({"per_light": True}, {"per_light": None}, "per_light"),
    ({}, {"voxel_size": -1.0}, "result.voxel_size"),
    ({}, {"origin": (1.0,)}, "result.origin"),
    ({}, {"samples": 0}, "result.samples"),
    ({}, {"lights": []}, "result.lights"),
])
def test_invalid_arguments_raise_before_anything_is_written(tmp_path, kwargs, result_fields, match):
    result = make_result((6, 9))
    for key, value in result_fields.items():
        setattr(result, key, value)
    target = tmp_path / "new_folder" / "bad.exr"
    with pytest.raises((ValueError, TypeError), match=match):
        write_exr(target, result, **kwargs)
    assert files_in(tmp_path) == []


def test_path_suffix_is_checked(tmp_path):
    with pytest.raises(ValueError, match=r"path.*\.exr.*bad\.png"):
        write_exr(tmp_path / "bad.png", make_result((4, 4)))
    with pytest.raises(TypeError, match="path"):
        write_exr(42, make_result((4, 4)))
    assert files_in(tmp_path) == []


@pytest.mark.parametrize("shape", [(6, 9), (3, 4, 5)])
def test_failed_write_leaves_target_and_no_temp_file(tmp_path, monkeypatch, shape):
    target = tmp_path / "keep.exr"
    target.write_bytes(b"old contents")

    def broken_write(self, filename):
        with open(filename, "wb") as handle:
            handle.write(b"partial")  # a writer that dies halfway
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(OpenEXR.File, "write", broken_write)
    with pytest.raises(OSError, match="simulated"):
        write_exr(target, make_result(shape))
    assert target.read_bytes() == b"old contents"
    assert files_in(tmp_path) == ["keep.exr"]


def test_write_creates_folder_and_replaces_file(tmp_path):
    target = tmp_path / "a" / "b" / "out.exr"
    write_exr(target, make_result((4, 4), seed=1))
    write_exr(target, make_result((4, 4), seed=2))
    np.testing.assert_array_equal(read_exr(target).shading, make_result((4, 4), seed=2).shading)
    assert files_in(target.parent) == ["out.exr"]


def test_read_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.exr"):
        read_exr(tmp_path / "missing.exr")


def test_atomic_write_and_path(tmp_path):
    with atomic_write(tmp_path / "t.txt", "w", encoding="utf-8") as handle:
        handle.write("hello")
    assert (tmp_path / "t.txt").read_text(encoding="utf-8") == "hello"
    with pytest.raises(RuntimeError):
        with atomic_write(tmp_path / "t.txt", "w") as handle:
            handle.write("half")
            raise RuntimeError("stop")
    assert (tmp_path / "t.txt").read_text(encoding="utf-8") == "hello"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "u.bin") as temp:
            temp.write_bytes(b"x")
            raise KeyboardInterrupt
    assert files_in(tmp_path) == ["t.txt"]
    with pytest.raises(ValueError, match="mode"):
        with atomic_write(tmp_path / "v.txt", "a"):
            pass


def test_image_exr_round_trip(tmp_path):
    import OpenEXR

    from warp_mas.io import write_image_exr

    image = np.random.default_rng(1).random((7, 11, 3)).astype(np.float32) * 100
    path = write_image_exr(tmp_path / "view.exr", image, attributes={"camera": "default"})
    with OpenEXR.File(str(path)) as f:
        np.testing.assert_array_equal(f.channels()["RGB"].pixels, image)
        assert f.header()["warpmas_camera"] == "default"
    with pytest.raises(ValueError, match="image"):
        write_image_exr(tmp_path / "bad.exr", image[..., :2])
    assert not (tmp_path / "bad.exr").exists()


def test_combined_only_results_write_without_layers(tmp_path):
    import warp_mas as wm

    scene = wm.Scene(np.full((4, 5, 6, 3), 0.1, np.float32), [wm.PointLight((1, 2, 3)), wm.PointLight((3, 1, 1))])
    result = wm.propagate(scene, device=DEVICE, per_light=False)
    data = read_exr(wm.write_exr(tmp_path / "combined.exr", result))
    np.testing.assert_array_equal(data.shading, result.shading)
    assert data.per_light is None
    with pytest.raises(ValueError, match="per_light"):
        wm.write_exr(tmp_path / "layers.exr", result, per_light=True)


# ----------------------------------------------------------------------------- damaged files

from warp_mas.io.exr import ExrFileError  # noqa: E402


def _plain_exr(path, header_extra, shape=(4, 5)):
    """A single-part RGB file with extra header attributes, written by the bindings directly."""
    img = np.random.default_rng(3).random(shape + (3,)).astype(np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(header_extra)
    OpenEXR.File(header, {"RGB": img}).write(str(path))
    return path


def test_a_truncated_exr_names_the_file(tmp_path):
    good = write_exr(tmp_path / "good.exr", make_result((6, 7)))
    data = good.read_bytes()
    for cut in (0, 10, len(data) // 2, len(data) - 5):
        bad = tmp_path / f"cut{cut}.exr"
        bad.write_bytes(data[:cut])
        with pytest.raises(ExrFileError, match=f"cut{cut}.exr: .*(truncated|damaged)"):
            read_exr(bad)


def test_ndim_3_on_a_single_part_is_a_clear_error(tmp_path):
    path = _plain_exr(tmp_path / "one.exr", {"warpmas_ndim": 3})
    with pytest.raises(ExrFileError, match=r"one.exr: .*ndim = 3.*part 0.*not a slice"):
        read_exr(path)


@pytest.mark.parametrize("attribute, value, match", [
    ("warpmas_light_positions", "[[1, 2], oops", "warpmas_light_positions is not valid JSON"),
    ("warpmas_voxel_size", "{", "warpmas_voxel_size is not valid JSON"),
    ("warpmas_light_colors", '"red"', "warpmas_light_colors must be a list"),
    ("warpmas_light_positions", "[[1, 2, 3, 4, 5]]", "warpmas_light_positions must have 2 or 3 components"),
    ("warpmas_light_intensities", '["a"]', "warpmas_light_intensities must be a list of numbers"),
    ("warpmas_ndim", 7, "warpmas_ndim must be 2 or 3"),
    ("warpmas_shape", np.array([9, 9], np.int32), r"metadata says shape \(9, 9\)"),
])
def test_bad_metadata_is_a_clear_error(tmp_path, attribute, value, match):
    path = _plain_exr(tmp_path / "meta.exr", {attribute: value})
    with pytest.raises(ExrFileError, match="meta.exr: .*" + match):
        read_exr(path)


def test_metadata_that_is_not_utf8_is_a_clear_error(tmp_path):
    path = _plain_exr(tmp_path / "utf.exr", {"warpmas_name": "\u00c5ngstr\u00f6m"})
    data = path.read_bytes()
    assert data.count("\u00c5".encode()) == 1
    path.write_bytes(data.replace("\u00c5".encode(), b"\xc3\x28"))  # an invalid UTF-8 sequence
    with pytest.raises(ExrFileError, match="utf.exr: .*UnicodeDecodeError"):
        read_exr(path)


def test_a_header_claiming_a_huge_image_is_refused_before_reading_pixels(tmp_path, monkeypatch):
    import struct

    import warp_mas.memory as memory

    path = _plain_exr(tmp_path / "wide.exr", {})
    data = bytearray(path.read_bytes())
    at = data.index(b"dataWindow\x00box2i\x00") + len(b"dataWindow\x00box2i\x00") + 4
    x0, y0, x1, y1 = struct.unpack("<iiii", data[at:at + 16])
    assert (x0, y0, x1, y1) == (0, 0, 4, 3)
    data[at:at + 16] = struct.pack("<iiii", 0, 0, 2**16 - 1, 3)  # 65536 x 4 pixels in a file of 1 KB
    path.write_bytes(bytes(data))
    monkeypatch.setattr(memory, "_host_available", lambda: 2**50)
    monkeypatch.setenv("WARP_MAS_MEMORY_LIMIT", "1M")  # less than the 6 MiB the header claims
    with pytest.raises(ExrFileError, match="wide.exr: reading the pixels its header declares needs about 6.0 MiB"):
        read_exr(path)
