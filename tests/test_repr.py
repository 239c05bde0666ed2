"""Objects show themselves briefly: reprs of a few hundred characters that name the shape, the
settings, the value range and the memory; a Result shows its picture in a notebook."""

import io

import numpy as np
import pytest
from PIL import Image

import warp_mas as wm
from warp_mas.describe import nbytes_text

from devices import DEVICE


@pytest.fixture(scope="module")
def scene_and_result():
    grid = np.zeros((6, 40, 50, 3), np.float32)
    grid[:, 10:20, 20:30] = (0.5, 0.25, 1.0)
    scene = wm.Scene(grid, [wm.PointLight((3.5, 2.5, 2.5)), wm.PointLight((3.5, 35.5, 45.5), intensity=3.0)],
                     name="box")
    return scene, wm.propagate(scene, device=DEVICE)


def test_nbytes_text():
    assert [nbytes_text(n) for n in (0, 1023, 1536, 5 * 2**20, 3 * 2**30)] == [
        "0 B", "1023 B", "1.5 KiB", "5.0 MiB", "3.0 GiB"]


def test_scene_repr(scene_and_result):
    scene, _ = scene_and_result
    text = repr(scene)
    assert text == "Scene('box', 6x40x50 grid, 2 lights, absorption 0..1, 140.6 KiB)"


def test_result_and_blackboard_repr(scene_and_result):
    _, result = scene_and_result
    text = repr(result)
    assert len(text) < 300 and "array(" not in text
    top = float(result.shading.max())
    assert text.startswith(f"Result('box', 6x40x50 grid, method='bresenham', combine='mean', 2 lights, "
                           f"shading 0..{top:.4g}, ")
    # shading 140.6 KiB + per-light 281.2 KiB, and the blackboard: 2 lights x 12000 cells x 32 bytes
    assert "421.9 KiB arrays + 750.0 KiB blackboard" in text
    assert repr(result.blackboard) == "Blackboard(2 lights x 6x40x50 cells, on cpu, 750.0 KiB)" or DEVICE != "cpu"


def test_exrdata_repr(scene_and_result, tmp_path):
    _, result = scene_and_result
    data = wm.read_exr(wm.write_exr(tmp_path / "box.exr", result))
    text = repr(data)
    assert len(text) < 300 and "array(" not in text
    assert text.startswith("ExrData('box', 6x40x50 grid, 2 light(s), method='bresenham', combine='mean', shading 0..")
    assert text.endswith(", 421.9 KiB)")


@pytest.mark.parametrize("shape", [(30, 40), (6, 40, 50)])
def test_result_shows_a_picture(shape):
    grid = np.zeros(shape + (3,), np.float32)
    lights = [wm.PointLight(tuple(n / 2 for n in shape))]
    result = wm.propagate(wm.Scene(grid, lights), device=DEVICE)
    png = result._repr_png_()
    image = np.asarray(Image.open(io.BytesIO(png)))
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and image.dtype == np.uint8 and image.ndim == 3
    if len(shape) == 2:
        assert image.shape == (30 * 12, 40 * 12, 3)  # enlarged by 512 // 40
    else:
        assert image.shape == (2 * 40 + 1, 3 * 50 + 2, 3)  # all 6 z-slices, 3 per row, 1-pixel gaps
    assert image.max() > 0  # an empty scene under one light is lit everywhere


def test_a_camera_view_shows_a_picture(scene_and_result):
    scene, result = scene_and_result
    camera = wm.Camera(position=(3.0, -30.0, 25.0), look_at=(3.0, 20.0, 25.0), size=(24, 32))
    view = wm.render_view(scene, result, camera, device=DEVICE)
    assert isinstance(view, np.ndarray) and view.shape == (24, 32, 3) and view.dtype == np.float32
    image = np.asarray(Image.open(io.BytesIO(view._repr_png_())))
    assert image.shape == (24, 32, 3) and image.dtype == np.uint8
    # the picture is the tone-mapped view, pixel for pixel
    from warp_mas.display import to_uint8, tonemap

    np.testing.assert_array_equal(image, to_uint8(tonemap(np.asarray(view))))
    assert view[0]._repr_png_() is None  # one row is not a picture
