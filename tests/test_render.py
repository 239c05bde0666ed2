"""Camera views of 3D scenes (warp_mas.render): background, surfaces, media, cameras."""

import math

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.render import Camera
from warp_mas.render import render_view as _render_view

from devices import DEVICE

BLACK = (0.0, 0.0, 0.0)


def render_view(*args, **kw):
    """One ray through each pixel centre (``samples=1``) and white surfaces (``colors=None``)
    unless a test asks otherwise: these tests follow single rays exactly."""
    kw.setdefault("samples", 1)
    kw.setdefault("colors", None)
    return _render_view(*args, **kw)


def light(z, y, x, **kw):
    return wm.PointLight(position=(z, y, x), **kw)


def render(scene, camera=None, method="exact", **kw):
    result = wm.propagate(scene, method, device=DEVICE)
    return render_view(scene, result, camera, device=DEVICE, **kw)


# -- background ---------------------------------------------------------------------------------


def test_empty_grid_shows_exactly_the_background_colour():
    scene = wm.Scene(absorption=np.zeros((8, 9, 10, 3), np.float32), lights=[light(4.5, 4.5, 4.5)])
    colour = (0.2, 0.35, 0.7)
    for camera in (Camera.from_scene(scene).replace(size=(17, 23)),
                   Camera(position=(4.0, 4.0, 5.0), look_at=(4.0, 9.0, 5.0), size=(9, 11))):  # inside
        img = render(scene, camera, background=colour)
        assert img.shape == camera.size + (3,) and img.dtype == np.float32
        np.testing.assert_array_equal(img, np.broadcast_to(np.float32(colour), img.shape))


def test_sky_background_is_a_gradient_along_up():
    scene = wm.Scene(absorption=np.zeros((4, 4, 4, 3), np.float32), lights=[light(2, 2, 2)])
    camera = Camera(position=(2.0, -20.0, 2.0), look_at=(2.0, 0.0, 2.0), fov_deg=90.0, size=(32, 8))
    img = render(scene, camera, method="bresenham")
    assert np.all(np.isfinite(img)) and img.min() > 0.0
    top, middle, bottom = img[0, 4], img[16, 4], img[-1, 4]
    assert top[2] > top[0]                  # bluish zenith
    assert not np.allclose(top, bottom)     # ground differs from sky
    assert np.allclose(img[:, 0], img[:, -1], atol=1e-6)  # symmetric left/right
    assert middle.sum() > top.sum()         # the horizon is the brightest


# -- surfaces -----------------------------------------------------------------------------------


def box_scene(light_pos):
    a = np.zeros((24, 24, 24, 3), np.float32)
    a[8:16, 8:16, 8:16] = 1.0
    return wm.Scene(absorption=a, lights=[light(*light_pos)])


def centre_pixel(scene, position, up, result):
    camera = Camera(position=position, look_at=(12.0, 12.0, 12.0), up=up, fov_deg=20.0, size=(9, 9))
    return render_view(scene, result, camera, background=BLACK, device=DEVICE)[4, 4]


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_face_toward_the_light_is_brighter(method):
    scene = box_scene((21.5, 12.0, 12.0))  # above the box
    result = wm.propagate(scene, method, device=DEVICE)
    top = centre_pixel(scene, (60.0, 12.0, 12.0), (0.0, 1.0, 0.0), result)
    bottom = centre_pixel(scene, (-40.0, 12.0, 12.0), (0.0, 1.0, 0.0), result)
    side = centre_pixel(scene, (12.0, -40.0, 12.0), (1.0, 0.0, 0.0), result)
    assert top.min() > 0.5
    assert np.all(top > 2.0 * bottom) and np.all(top > 2.0 * side)

    scene = box_scene((12.0, 12.0, 21.5))  # on the +x side
    result = wm.propagate(scene, method, device=DEVICE)
    plus_x = centre_pixel(scene, (12.0, 12.0, 60.0), (1.0, 0.0, 0.0), result)
    minus_x = centre_pixel(scene, (12.0, 12.0, -40.0), (1.0, 0.0, 0.0), result)
    assert np.all(plus_x > 2.0 * minus_x) and minus_x.max() > 0.0  # the fill light reaches it


def test_surface_shading_follows_light_colour_and_ambient_zero_is_black_in_shadow():
    scene = box_scene((21.5, 12.0, 12.0)).replace(lights=[light(21.5, 12.0, 12.0, color=(1.0, 0.5, 0.25))])
    result = wm.propagate(scene, "exact", device=DEVICE)
    camera = Camera(position=(60.0, 12.0, 12.0), look_at=(12.0, 12.0, 12.0), up=(0, 1, 0), fov_deg=20.0,
                    size=(9, 9))
    top = render_view(scene, result, camera, background=BLACK, ambient=0.0, device=DEVICE)[4, 4]
    np.testing.assert_allclose(top / top[0], [1.0, 0.5, 0.25], rtol=1e-5)
    bottom = render_view(scene, result, camera.replace(position=(-40.0, 12.0, 12.0)), background=BLACK,
                         ambient=0.0, device=DEVICE)[4, 4]
    np.testing.assert_array_equal(bottom, 0.0)


# -- media ----------------------------------------------------------------------------------------

SLAB = (0.1, 0.8, 0.1)  # absorbs green: transmits magenta


def wall_scene(with_slab):
    """x is the depth axis: slab at x in [6, 8) over y < 8, opaque wall at x >= 36, light between."""
    a = np.zeros((16, 16, 40, 3), np.float32)
    a[:, :, 36:] = 1.0
    if with_slab:
        a[:, :8, 6:8] = SLAB
    return wm.Scene(absorption=a, lights=[light(8.0, 8.0, 24.0)])


WALL_CAMERA = Camera(position=(8.0, 8.0, -40.0), look_at=(8.0, 8.0, 20.0), fov_deg=16.0, size=(24, 24))


def test_semi_opaque_slab_in_front_of_a_wall_transmits_exactly_beer_lambert():
    clear = render(wall_scene(False), WALL_CAMERA, background=BLACK, ambient=0.0, albedo=0.0)
    tinted = render(wall_scene(True), WALL_CAMERA, background=BLACK, ambient=0.0, albedo=0.0)
    sigma = -np.log1p(-np.array(SLAB))
    checked = 0
    for row in range(WALL_CAMERA.height):
        for col in range(WALL_CAMERA.width):
            d = WALL_CAMERA.ray_direction(row + 0.5, col + 0.5)
            o = np.array(WALL_CAMERA.position)
            p6, p8, p36 = (o + d * (x - o[2]) / d[2] for x in (6.0, 8.0, 36.0))
            if not (all(0.5 < p[1] < 7.5 and 0.5 < p[0] < 15.5 for p in (p6, p8))
                    and 0.5 < p36[1] < 15.5 and 0.5 < p36[0] < 15.5):  # through the slab, onto the wall
                continue
            length = 2.0 / d[2]
            assert clear[row, col].min() > 0.1
            np.testing.assert_allclose(tinted[row, col], clear[row, col] * np.exp(-sigma * length), rtol=2e-5)
            checked += 1
    assert checked > 20


def test_semi_opaque_slab_tints_the_wall_with_its_transmitted_colour():
    img = render(wall_scene(True), WALL_CAMERA, background=BLACK)  # default albedo, ambient
    d_through = WALL_CAMERA.ray_direction(12.0, 18.0)  # right half of the image: low y (right = -y)
    d_beside = WALL_CAMERA.ray_direction(12.0, 6.0)
    o = np.array(WALL_CAMERA.position)
    assert (o + d_through * (7.0 - o[2]) / d_through[2])[1] < 8.0
    assert (o + d_beside * (7.0 - o[2]) / d_beside[2])[1] > 8.0
    through, beside = img[12, 18], img[12, 6]
    assert beside[1] / beside[0] > 0.9                        # white wall
    assert through[1] / through[0] < 0.5 * beside[1] / beside[0]  # magenta through the slab
    assert through[0] > 0.5 * beside[0]                       # red and blue mostly pass


def test_lit_medium_glows_and_shadowed_medium_does_not():
    a = np.zeros((8, 8, 8, 3), np.float32)
    a[:, :, 2:6] = (0.3, 0.3, 0.3)
    scene = wm.Scene(absorption=a, lights=[light(4.0, 4.0, 7.5)])
    result = wm.propagate(scene, "exact", device=DEVICE)
    camera = Camera(position=(4.0, 4.0, -30.0), look_at=(4.0, 4.0, 4.0), fov_deg=5.0, size=(3, 3))
    lit = render_view(scene, result, camera, background=BLACK, albedo=1.0, device=DEVICE)[1, 1]
    dark = render_view(scene, result.shading * 0.0, camera, background=BLACK, albedo=1.0, device=DEVICE)[1, 1]
    assert lit.min() > 0.05
    np.testing.assert_array_equal(dark, 0.0)
    half = render_view(scene, result, camera, background=BLACK, albedo=0.5, device=DEVICE)[1, 1]
    np.testing.assert_allclose(half, 0.5 * lit, rtol=1e-5)


def test_exposure_scales_the_scene_not_the_background():
    scene = box_scene((21.5, 12.0, 12.0))
    result = wm.propagate(scene, "bresenham", device=DEVICE)
    camera = Camera.from_scene(scene).replace(size=(16, 16))
    one = render_view(scene, result, camera, background=BLACK, device=DEVICE)
    two = render_view(scene, result, camera, background=BLACK, exposure=2.0, device=DEVICE)
    np.testing.assert_allclose(two, 2.0 * one, rtol=1e-6)
    sky = render_view(scene, result, camera, exposure=2.0, device=DEVICE)
    again = render_view(scene, result, camera, exposure=2.0, device=DEVICE)
    np.testing.assert_array_equal(sky, again)  # deterministic
    corner = render_view(scene, result, camera, device=DEVICE)[0, 0]
    np.testing.assert_array_equal(sky[0, 0], corner)  # background pixel: not scaled


def test_camera_inside_a_medium_gives_finite_values():
    a = np.full((10, 10, 10, 3), 0.2, np.float32)
    a[:2] = 1.0
    scene = wm.Scene(absorption=a, lights=[light(8.5, 5.0, 5.0)])
    img = render(scene, Camera(position=(5.0, 5.0, 5.0), look_at=(0.0, 5.0, 9.0), size=(12, 12)), method="bresenham")
    assert np.all(np.isfinite(img)) and img.max() > 0.0


# -- cameras --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, field, value",
    [
        (dict(position=(1, 2, 3), look_at=(1, 2, 3)), "look_at", "(1.0, 2.0, 3.0)"),
        (dict(position=(0, 0, 0), look_at=(5, 0, 0)), "up", "(1.0, 0.0, 0.0)"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), up=(0, 0, 0)), "up", "(0.0, 0.0, 0.0)"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), fov_deg=0.0), "fov_deg", "0.0"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), fov_deg=180), "fov_deg", "180"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), fov_deg=-5.0), "fov_deg", "-5.0"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), fov_deg=float("nan")), "fov_deg", "nan"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), size=(0, 10)), "size", "(0, 10)"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), size=(10, -1)), "size", "(10, -1)"),
        (dict(position=(0, 0, 0), look_at=(0, 1, 0), size=(10,)), "size", "(10,)"),
        (dict(position=(0, 0), look_at=(0, 1, 0)), "position", "(0, 0)"),
        (dict(position=(0, 0, float("inf")), look_at=(0, 1, 0)), "position", "inf"),
    ],
)
def test_camera_validation(kwargs, field, value):
    with pytest.raises(ValueError) as err:
        Camera(**kwargs)
    assert f"Camera.{field}" in str(err.value) and value in str(err.value)


def test_camera_type_errors_and_scene_table_errors():
    with pytest.raises(TypeError, match="Camera.size"):
        Camera(position=(0, 0, 0), look_at=(0, 1, 0), size=(10.5, 10))
    with pytest.raises(TypeError, match="Camera.fov_deg"):
        Camera(position=(0, 0, 0), look_at=(0, 1, 0), fov_deg="wide")
    scene = wm.Scene(absorption=np.zeros((4, 4, 4, 3), np.float32), lights=[light(2, 2, 2)],
                     camera={"position": [1, 2, 3], "zoom": 2})
    with pytest.raises(ValueError, match="zoom"):
        Camera.from_scene(scene)
    flat = wm.Scene(absorption=np.zeros((4, 4, 3), np.float32), lights=[wm.PointLight(position=(2, 2))])
    with pytest.raises(ValueError, match="3D"):
        Camera.from_scene(flat)
    with pytest.raises(ValueError, match="3D"):
        render_view(flat, np.zeros((4, 4, 3), np.float32), device=DEVICE)
    with pytest.raises(ValueError, match="shape"):
        render_view(scene.replace(camera=None), np.zeros((4, 4, 5, 3), np.float32), device=DEVICE)
    with pytest.raises(ValueError, match="background"):
        render_view(scene.replace(camera=None), np.zeros((4, 4, 4, 3), np.float32), background="night",
                    device=DEVICE)


def test_camera_from_scene_table():
    table = {"position": [3.0, -10.0, 2.0], "look_at": [2.0, 2.0, 2.0], "fov_deg": 30, "size": [20, 30]}
    scene = wm.Scene(absorption=np.zeros((4, 4, 4, 3), np.float32), lights=[light(2, 2, 2)], camera=table)
    camera = Camera.from_scene(scene)
    assert camera == Camera(position=(3, -10, 2), look_at=(2, 2, 2), up=(1, 0, 0), fov_deg=30.0, size=(20, 30))
    partial = Camera.from_scene(scene.replace(camera={"position": [3.0, -10.0, 2.0]}))
    assert partial.look_at == (2.0, 2.0, 2.0) and partial.size == (512, 512)
    only_size = Camera.from_scene(scene.replace(camera={"size": [10, 40]}))
    assert only_size.size == (10, 40)


def test_camera_basis_orientation():
    camera = Camera(position=(5.0, 0.0, 5.0), look_at=(5.0, 10.0, 5.0))  # looking along +y, +z up
    forward, right, up = camera.basis()
    np.testing.assert_allclose(forward, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(right, [0, 0, 1], atol=1e-12)   # +x on the right
    np.testing.assert_allclose(up, [1, 0, 0], atol=1e-12)
    assert camera.ray_direction(0.0, camera.width / 2)[0] > 0  # row 0 is the top


def corners_in_view(camera, shape):
    pos = np.array(camera.position)
    forward, right, up = camera.basis()
    tan_half = math.tan(math.radians(camera.fov_deg) / 2)
    for corner in np.array(np.meshgrid(*[[0, n] for n in shape], indexing="ij")).reshape(3, -1).T:
        v = corner - pos
        depth = v @ forward
        if not (depth > 0 and abs(v @ up / depth) < tan_half and abs(v @ right / depth) < tan_half * camera.aspect):
            return False
    return True


@pytest.mark.parametrize("up, size", [((1, 0, 0), (30, 80)), ((0, 0.5, 0), (64, 16)), ((0, 1, 1), (5, 5))])
def test_framing_keeps_the_grid_in_view_for_any_up_and_aspect(up, size):
    shape = (7, 50, 13)
    camera = Camera.framing(shape, up=up, size=size, fov_deg=25.0)
    assert camera.size == size and camera.fov_deg == 25.0
    assert corners_in_view(camera, shape)


def test_default_camera_frames_the_grid():
    shape = (20, 30, 40)
    a = np.zeros(shape + (3,), np.float32)
    a[8:12, 13:17, 18:22] = 1.0  # a small box at the grid centre
    scene = wm.Scene(absorption=a, lights=[light(18.5, 15.0, 20.0)])
    camera = Camera.from_scene(scene)
    assert camera.size == (512, 512) and camera.up == (1.0, 0.0, 0.0)
    pos = np.array(camera.position)
    assert not np.all((pos >= 0) & (pos <= shape))               # outside the grid
    assert pos[0] > shape[0]                                     # above it
    assert corners_in_view(camera, shape)                        # every grid corner is in the image
    img = render(scene, camera.replace(size=(33, 33)), background=BLACK)
    assert np.any(img[12:21, 12:21] > 0.0)                        # the box near the image centre
    assert np.all(img[:3] == 0.0) and np.all(img[:, :3] == 0.0)   # border shows the background


@pytest.mark.parametrize("position", [(80.0, 70.0, 90.0), (20.0, -30.0, 25.0), (-15.0, 50.0, -20.0)])
def test_jumps_across_empty_bricks_leave_the_image_as_it_was(position):
    """Rays cross the empty cubes of bricks ahead of them in one jump (``ViewRenderer.bricks``):
    the image equals a march through every cell, bit for bit (the jumps land on the very floats
    the cell-by-cell walk reaches), from cameras outside the grid on several sides."""
    import warp as wp

    from warp_mas.render import Camera, ViewRenderer

    rng = np.random.default_rng(5)
    shape = (60, 40, 70)
    a = np.zeros(shape + (3,), np.float32)
    for _ in range(6):  # a few opaque boxes and tinted media far apart: wide empty space between
        lo = rng.integers(0, np.array(shape) - 6)
        a[tuple(slice(int(v), int(v) + 5) for v in lo)] = rng.choice([1.0, 0.3]) * rng.uniform(0.4, 1.0, 3)
    scene = wm.Scene(a, [wm.PointLight((55.0, 20.0, 35.0))])
    result = wm.propagate(scene, "bresenham", device=DEVICE)
    camera = Camera(position=position, look_at=(30.0, 20.0, 35.0), size=(48, 64))
    jumping = ViewRenderer(scene, result, device=DEVICE)
    assert jumping.bricks.numpy().max() >= 2, "the scene should have empty cubes of bricks"
    every_cell = ViewRenderer(scene, result, device=DEVICE)
    every_cell.bricks = wp.zeros_like(every_cell.bricks)  # as if every brick held something
    np.testing.assert_array_equal(jumping.render(camera, samples=2), every_cell.render(camera, samples=2))
