"""The pictures the command line writes: legible (not washed out), large enough, objects drawn.

The preview metrics are computed here from the pixels, with their own formulas (no code of
``warp_mas.display`` or ``warp_mas.previews`` is used to judge a picture).
"""

from pathlib import Path

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.display import auto_exposure, picture
from warp_mas.palette import material_tint, surface_colors
from warp_mas.previews import camera_view, difference_picture, shading_picture, view_picture

from devices import DEVICE

SCENES = Path(__file__).resolve().parent.parent / "scenes"
PAPER_2D = sorted(p for p in SCENES.glob("paper_*.toml"))
SCENES_3D = sorted(p for p in SCENES.glob("*.toml") if wm.load_scene(p).ndim == 3)


def metrics(image: np.ndarray) -> tuple[float, float, int]:
    """(fraction of near-white pixels: every channel > 0.8; luminance std; longer side)."""
    rgb = np.asarray(image, np.float64) / 255.0
    near_white = float(np.all(rgb > 0.8, axis=-1).mean())
    luminance = rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722
    return near_white, float(luminance.std()), max(rgb.shape[:2])


def check_legible(image, name):
    white, std, side = metrics(image)
    assert white <= 0.25, f"{name}: {100 * white:.0f}% of the pixels are near white"
    assert std >= 0.12, f"{name}: luminance std {std:.3f} < 0.12 (washed out)"
    assert side >= 512, f"{name}: longer side {side} px < 512"


def check_objects_drawn(image, absorption, name):
    """At the centre pixel of every object cell away from an outline: opaque cells green, tinted
    glass in the hue it lets through (its least absorbed channel brighter than its most absorbed)."""
    a = np.asarray(absorption, np.float64)
    factor = image.shape[0] // a.shape[0]
    centres = image[factor // 2::factor, factor // 2::factor].astype(int)
    padded = np.pad(a, ((1, 1), (1, 1), (0, 0)), mode="edge")
    interior = np.ones(a.shape[:2], bool)  # cells whose 4 neighbours hold the same material (no outline)
    for dy, dx in ((0, 1), (2, 1), (1, 0), (1, 2)):
        interior &= np.all(padded[dy:dy + a.shape[0], dx:dx + a.shape[1]] == a, axis=-1)
    opaque = (a.min(axis=-1) >= 1.0) & interior
    if opaque.any():
        px = centres[opaque]
        green = (px[:, 1] > px[:, 0] + 30) & (px[:, 1] > px[:, 2] + 30)
        assert green.mean() > 0.9, f"{name}: opaque cells not drawn green ({green.mean():.2f})"
    tinted = (a.max(axis=-1) > 0) & (a.min(axis=-1) < 1.0) & (a.max(axis=-1) - a.min(axis=-1) > 0.02) & interior
    if tinted.any():
        px, cells = centres[tinted], a[tinted]
        rows = np.arange(len(px))
        hue = px[rows, np.argmin(cells, axis=-1)] > px[rows, np.argmax(cells, axis=-1)] + 20
        assert hue.mean() > 0.9, f"{name}: glass not drawn in its colour ({hue.mean():.2f})"


@pytest.mark.parametrize("path", PAPER_2D, ids=lambda p: p.stem)
def test_2d_paper_previews_are_legible(path):
    scene = wm.load_scene(path)
    image = shading_picture(scene, wm.propagate(scene, device=DEVICE).shading)
    check_legible(image, path.stem)
    check_objects_drawn(image, scene.absorption, path.stem)


@pytest.mark.parametrize("path", SCENES_3D, ids=lambda p: p.stem)
def test_3d_views_are_legible(path):
    scene = wm.load_scene(path)
    image, stops, camera = camera_view(scene, wm.propagate(scene, device=DEVICE), device=DEVICE)
    assert camera.size[0] * camera.size[1] >= 512 * 512
    check_legible(view_picture(image), path.stem)


def test_the_metric_fails_washed_out_and_small_pictures():
    grey = np.full((600, 600, 3), 225, np.uint8)  # the old previews: near white, flat
    white, std, _ = metrics(grey)
    assert white == 1.0 and std < 1e-12
    half = np.zeros((256, 256, 3), np.uint8)
    half[:, :128] = 255
    assert metrics(half) == (0.5, 0.5, 256)


# -- exposure and tone --------------------------------------------------------------------------


def test_auto_exposure_puts_the_lit_level_at_paper_white():
    shading = np.zeros((10, 100, 3))
    shading[:, 10:] = 2.0          # 90% lit at 2.0, the rest umbra
    stops = auto_exposure(shading, gamma=1.0, white=0.78)
    assert stops == pytest.approx(np.log2(0.78 / 2.0))
    assert auto_exposure(shading, gamma=2.0, white=0.5) == pytest.approx(np.log2(0.25 / 2.0))
    green = np.zeros((4, 4, 3))
    green[..., 1] = 0.5             # exposed by its brightest channel
    assert auto_exposure(green, gamma=1.0, white=1.0) == pytest.approx(1.0)
    assert auto_exposure(np.zeros((3, 3, 3))) == 0.0
    with pytest.raises(ValueError, match="white"):
        auto_exposure(shading, white=0.0)


def test_picture_keeps_the_papers_meaning():
    shading = np.ones((32, 32, 3))
    shading[:, 16:] = 0.5          # penumbra
    shading[24:, :] = 0.0          # umbra
    img = picture(shading, 0.0, None, curve="clamp", gamma=1.0)
    assert tuple(img[0, 0]) == (255, 255, 255) and tuple(img[0, 20]) == (128, 128, 128)
    assert tuple(img[30, 5]) == (0, 0, 0)


# -- objects, outlines, lights --------------------------------------------------------------------


def test_objects_are_painted_outlined_and_lights_marked():
    a = np.zeros((32, 32, 3), np.float32)
    a[10:20, 4:12] = 1.0                       # opaque block
    a[10:20, 20:28] = (0.02, 0.3, 0.3)         # red glass
    shading = np.ones((32, 32, 3), np.float32)
    shading[a.max(-1) > 0] = 0.0
    img = picture(shading, 0.0, None, a, alpha=1.0, lights=[(3.0, 16.0)], min_size=256, gamma=1.0)
    assert img.shape == (256, 256, 3)          # 32 cells enlarged by 8
    inner = img[15 * 8 + 4, 8 * 8 + 4]         # inside the block: the paper's green
    assert inner[1] > inner[0] + 40 and inner[1] > inner[2] + 40
    glass = img[15 * 8 + 4, 24 * 8 + 4]        # inside the glass: red
    assert glass[0] > glass[1] + 80 and abs(int(glass[1]) - int(glass[2])) < 3
    edge = img[10 * 8, 8 * 8 + 4]              # top edge of the block: darker outline
    assert edge.astype(int).sum() < 0.6 * inner.astype(int).sum()
    marker = img[3 * 8, 16 * 8]                # the light: a pale yellow disc
    assert marker[0] > 200 and marker[1] > 180 and marker[2] < 160
    plain = picture(shading, 0.0, None, lights=None, min_size=256, gamma=1.0)
    assert tuple(plain[15 * 8 + 4, 8 * 8 + 4]) == (0, 0, 0)   # --no-objects: the umbra-black cell


def test_material_tint_is_the_colour_let_through():
    tint = material_tint(np.array([[0.5, 0.5, 0.5], [0.005, 0.08, 0.08], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(tint[0], [0.45] * 3, rtol=1e-9)          # grey smoke: grey
    k = np.log(0.45) / np.log(0.92)
    np.testing.assert_allclose(tint[1], [0.995 ** k, 0.45, 0.45], rtol=1e-9)  # red glass: red
    np.testing.assert_allclose(tint[2], [1, 1, 1])
    np.testing.assert_allclose(tint[3], [0, 0, 0])


def test_surface_colors_use_albedo_then_one_colour_per_object():
    scene = wm.load_scene(SCENES / "soft3d_area.toml")
    colors = surface_colors(scene)
    floor, ball = colors[0, 30, 30], colors[10, 20, 20]
    assert not np.allclose(floor, ball)                    # two objects, two colours
    albedo = np.full(scene.shape + (3,), 0.25, np.float32)

    class WithAlbedo:  # what a Scene with an albedo looks like to the palette
        absorption, shape, objects = scene.absorption, scene.shape, scene.objects

    WithAlbedo.albedo = albedo
    np.testing.assert_array_equal(surface_colors(WithAlbedo), albedo)
    WithAlbedo.albedo = np.zeros_like(albedo)               # all zero: no albedo given
    np.testing.assert_array_equal(surface_colors(WithAlbedo), colors)


def test_difference_map_has_a_colour_bar():
    a = np.zeros((64, 64, 3))
    b = np.zeros((64, 64, 3))
    a[:32] = 1.0
    img = difference_picture(a, b)
    assert img.shape[0] == 512 and img.shape[1] > 512 + 20          # the bar on the right
    assert img[100, 10, 0] > 150 and img[100, 10, 2] < 100          # positive: red
    assert tuple(img[400, 10]) == (255, 255, 255)                   # zero: white


# -- anti-aliasing --------------------------------------------------------------------------------


def test_view_anti_aliasing_is_deterministic_and_smooths_edges():
    from warp_mas.render import Camera, render_view

    a = np.zeros((16, 16, 16, 3), np.float32)
    a[4:12, 4:12, 4:12] = 1.0
    scene = wm.Scene(absorption=a, lights=[wm.PointLight(position=(14.5, 8.0, 8.0))])
    result = wm.propagate(scene, "exact", device=DEVICE)
    camera = Camera(position=(8.0, -30.0, 8.3), look_at=(8.0, 8.0, 8.3), fov_deg=20.0, size=(24, 24))
    one = render_view(scene, result, camera, samples=1, background=(0, 0, 0), device=DEVICE)
    four = render_view(scene, result, camera, samples=4, background=(0, 0, 0), device=DEVICE)
    again = render_view(scene, result, camera, samples=4, background=(0, 0, 0), device=DEVICE)
    np.testing.assert_array_equal(four, again)
    lit = one.max()
    levels_one = np.unique(np.round(one[..., 0] / lit, 3))
    levels_four = np.unique(np.round(four[..., 0] / lit, 3))
    assert len(levels_four) > len(levels_one)                       # partial coverage at edges
    np.testing.assert_allclose(four.mean(), one.mean(), rtol=0.1)


def test_scale_bar_is_as_long_as_it_says():
    from warp_mas.annotate import scale_bar

    img = scale_bar(np.full((200, 400, 3), 128, np.uint8), 4.0, "cells")   # 4 px per cell
    white_rows = np.all(img == 255, axis=-1)
    longest = max(int(row.sum()) for row in white_rows)
    # a fifth of 400 px is 20 cells: the bar is 20 cells = 80 px (+1 for the closed rectangle)
    assert longest in (80, 81)


def test_labels_scale_with_the_picture():
    from warp_mas.display import side_by_side

    small = side_by_side([np.zeros((64, 200, 3), np.uint8)] * 2, labels=["a", "b"])
    large = side_by_side([np.zeros((64, 800, 3), np.uint8)] * 2, labels=["a", "b"])
    assert large.shape[0] - 64 > small.shape[0] - 64 + 10                   # a taller label strip
