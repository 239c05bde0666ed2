"""A volume EXR whose parts are stored out of order (another writer, a tool that rewrote the
file) comes back in z order: slices are placed by their ``warpmas_slice`` attribute, or by their
``sliceNNNN`` name where the attribute is absent, never by their position in the file."""

import numpy as np
import OpenEXR
import pytest

from warp_mas.io import read_exr, write_exr
from warp_mas.result import Result
from warp_mas.scene import PointLight


def volume_result(shape=(5, 3, 4)):
    rng = np.random.default_rng(3)
    per_light = rng.random((1,) + shape + (3,)).astype(np.float32)
    per_light[0, :, 0, 0, 0] = np.arange(shape[0])  # z written into the pixels
    return Result(shading=per_light[0].copy(), per_light=per_light, blackboard=None, method="exact", combine="mean",
                  lights=[PointLight(position=tuple(n / 2 for n in shape))], voxel_size=1.0, origin=(0.0, 0.0, 0.0),
                  name="slices", samples=1)


def rewrite_parts(src, dst, order, keep_attribute=True):
    """Copy ``src``'s parts into ``dst`` in the order ``order`` (indices of the source parts)."""
    exr = OpenEXR.File(str(src))
    parts = []
    for k in order:
        part = exr.parts[k]
        header = {key: value for key, value in part.header.items()
                  if key not in ("dataWindow", "displayWindow", "name", "chunkCount", "type", "version")}
        if not keep_attribute:
            header.pop("warpmas_slice", None)
        channels = {name: np.ascontiguousarray(ch.pixels) for name, ch in part.channels.items()}
        parts.append(OpenEXR.Part(header, channels, part.header["name"]))
    OpenEXR.File(parts).write(str(dst))


@pytest.mark.parametrize("keep_attribute", [True, False], ids=["by warpmas_slice", "by name"])
def test_parts_out_of_order_come_back_in_z_order(tmp_path, keep_attribute):
    result = volume_result()
    src = write_exr(tmp_path / "v.exr", result)
    order = [3, 0, 4, 2, 1]
    rewrite_parts(src, tmp_path / "shuffled.exr", order, keep_attribute)
    stored = OpenEXR.File(str(tmp_path / "shuffled.exr"))
    assert [p.header["name"] for p in stored.parts] == [f"slice{k:04d}" for k in order]
    data = read_exr(tmp_path / "shuffled.exr")
    np.testing.assert_array_equal(data.shading, result.shading)
    np.testing.assert_array_equal(data.per_light, result.per_light)
