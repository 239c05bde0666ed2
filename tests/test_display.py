"""Tone mapping, slices, montages and the PNG/GIF previews."""

from __future__ import annotations

import os

import numpy as np
import pytest
from PIL import Image

from warp_mas.display import side_by_side, slice_grid, slice_view, to_uint8, tonemap, upscale_nearest
from warp_mas.io import write_gif, write_png

CURVES = ["aces", "reinhard", "clamp"]


@pytest.mark.parametrize("curve", CURVES)
@pytest.mark.parametrize("gamma", [2.2, "srgb", None])
def test_tonemap_is_monotone_and_in_range(curve, gamma):
    x = np.concatenate([[-np.inf, -5.0, np.nan, 0.0], np.geomspace(1e-6, 1e8, 500), [np.inf]])
    y = tonemap(x, curve=curve, gamma=gamma)
    assert y.dtype == np.float32 and y.shape == x.shape
    assert np.all(np.isfinite(y)) and y.min() >= 0.0 and y.max() <= 1.0
    finite = np.isfinite(x) & (x >= 0)
    assert np.all(np.diff(y[finite]) >= 0)
    assert y[np.isnan(x)] == 0.0 and y[x == -np.inf] == 0.0 and y[-1] == 1.0
    if curve != "clamp":
        assert tonemap(np.array([1e-3]), curve=curve)[0] < tonemap(np.array([1e-2]), curve=curve)[0]


@pytest.mark.parametrize("curve", CURVES)
def test_exposure_doubles(curve):
    x = np.random.default_rng(0).random((8, 8, 3)) * 4.0
    np.testing.assert_allclose(tonemap(x, exposure=1.0, curve=curve), tonemap(2.0 * x, curve=curve), rtol=1e-6)
    np.testing.assert_allclose(tonemap(x, exposure=-2.0, curve=curve), tonemap(x / 4.0, curve=curve), rtol=1e-6)


def test_tonemap_curves_and_gamma():
    assert tonemap(np.array([0.5]), curve="clamp", gamma=None)[0] == pytest.approx(0.5)
    assert tonemap(np.array([0.5]), curve="clamp", gamma=2.0)[0] == pytest.approx(0.5 ** 0.5)
    assert tonemap(np.array([1.0]), curve="reinhard", gamma=None)[0] == pytest.approx(0.5)
    assert tonemap(np.array([0.18]), curve="clamp", gamma="srgb")[0] == pytest.approx(0.4613561, abs=1e-6)
    assert tonemap(np.array([100.0]), curve="aces", gamma=None)[0] == pytest.approx(1.0)
    for bad in [dict(curve="filmic"), dict(gamma=0.0), dict(gamma="linear"), dict(exposure=np.nan),
                dict(exposure="1"), dict(exposure=100.0)]:
        with pytest.raises((ValueError, TypeError), match=next(iter(bad))):
            tonemap(np.ones(3), **bad)


def test_to_uint8():
    out = to_uint8(np.array([-1.0, 0.0, 0.5, 1.0, 2.0, np.nan]))
    np.testing.assert_array_equal(out, [0, 0, 128, 255, 255, 0])
    already = np.arange(6, dtype=np.uint8)
    np.testing.assert_array_equal(to_uint8(already), already)


def test_slice_view_shapes():
    vol = np.random.default_rng(0).random((4, 5, 6, 3)).astype(np.float32)
    assert slice_view(vol).shape == (5, 6, 3)
    np.testing.assert_array_equal(slice_view(vol), vol[2])
    assert slice_view(vol, axis=1, index=0).shape == (4, 6, 3)
    assert slice_view(vol, axis=2, index=-1).shape == (4, 5, 3)
    np.testing.assert_array_equal(slice_view(vol, axis=2, index=-1), vol[:, :, -1])
    assert slice_view(vol[..., 0], axis=0, index=3).shape == (5, 6)
    assert slice_view(vol, axis=1).flags.c_contiguous
    with pytest.raises(ValueError, match="index"):
        slice_view(vol, axis=0, index=4)
    with pytest.raises(ValueError, match="axis"):
        slice_view(vol, axis=3)
    with pytest.raises(ValueError, match="volume"):
        slice_view(vol[0, 0])


def test_slice_grid_shapes():
    vol = np.random.default_rng(0).random((10, 4, 5, 3)).astype(np.float32)
    grid = slice_grid(vol, count=9, gap=1)
    assert grid.shape == (3 * 4 + 2, 3 * 5 + 2, 3)
    np.testing.assert_array_equal(grid[:4, :5], vol[0])
    np.testing.assert_array_equal(grid[-4:, -5:], vol[9])  # first and last slices included
    assert slice_grid(vol, axis=2, count=2, gap=0).shape == (10, 2 * 4, 3)
    assert slice_grid(vol, count=50, gap=0).shape == (3 * 4, 4 * 5, 3)  # at most 10 slices: 4 columns, 3 rows
    assert slice_grid(vol[..., 0], count=4, columns=4, gap=2).shape == (4, 4 * 5 + 3 * 2)


def test_side_by_side_sizes():
    a = np.zeros((10, 20, 3), np.float32)
    b = np.full((6, 7), 255, np.uint8)
    out = side_by_side([a, b], gap=4)
    assert out.shape == (10, 20 + 4 + 7, 3) and out.dtype == np.uint8
    assert np.all(out[:6, 24:] == 255) and np.all(out[6:, 24:] == 0)
    labelled = side_by_side([a, b], labels=["left", "right"], gap=4)
    assert labelled.shape[1] == out.shape[1] and labelled.shape[0] > out.shape[0]
    strip = labelled.shape[0] - 10
    assert labelled[:strip].max() > 0  # some text was drawn
    with pytest.raises(ValueError, match="labels"):
        side_by_side([a, b], labels=["one"])


def test_upscale_nearest():
    img = np.arange(6, dtype=np.float32).reshape(2, 3)
    big = upscale_nearest(img, 3)
    assert big.shape == (6, 9)
    np.testing.assert_array_equal(big[::3, ::3], img)
    np.testing.assert_array_equal(big[3:6, 6:9], np.full((3, 3), 5.0))
    assert upscale_nearest(np.zeros((2, 2, 3)), 2).shape == (4, 4, 3)
    with pytest.raises(ValueError, match="factor"):
        upscale_nearest(img, 0)


def test_write_png(tmp_path):
    hdr = np.random.default_rng(0).random((9, 13, 3)).astype(np.float32) * 5.0
    hdr[0, 0] = [np.inf, np.nan, -1.0]
    path = write_png(tmp_path / "sub" / "p.png", hdr, exposure=-1.0, curve="reinhard")
    with Image.open(path) as img:
        assert img.format == "PNG" and img.size == (13, 9) and img.mode == "RGB"
        pixels = np.asarray(img)
    np.testing.assert_array_equal(pixels, to_uint8(tonemap(hdr, exposure=-1.0, curve="reinhard")))
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    with Image.open(write_png(tmp_path / "g.png", grey)) as img:
        assert img.mode == "L"
        np.testing.assert_array_equal(np.asarray(img), grey)
    with pytest.raises(ValueError, match="tone-mapping"):
        write_png(tmp_path / "u.png", grey, exposure=1.0)
    with pytest.raises(ValueError, match=r"\.png"):
        write_png(tmp_path / "p.jpg", hdr)
    assert sorted(os.listdir(tmp_path)) == ["g.png", "sub"]


def test_write_gif(tmp_path):
    frames = [np.full((8, 10, 3), v, np.float32) for v in (0.0, 0.5, 2.0, 8.0)]
    path = write_gif(tmp_path / "a.gif", frames, fps=10)
    with Image.open(path) as img:
        assert img.format == "GIF" and img.size == (10, 8)
        assert img.n_frames == 4
        assert img.info["duration"] == 100
    uint8_frames = [np.full((4, 4, 3), v, np.uint8) for v in (0, 100, 200)]
    with Image.open(write_gif(tmp_path / "b.gif", uint8_frames, fps=25)) as img:
        assert img.n_frames == 3
    with pytest.raises(ValueError, match="same shape"):
        write_gif(tmp_path / "c.gif", [np.zeros((4, 4)), np.zeros((5, 4))])
    with pytest.raises(ValueError, match="fps"):
        write_gif(tmp_path / "c.gif", frames, fps=0)
    assert sorted(os.listdir(tmp_path)) == ["a.gif", "b.gif"]
