"""Physics against analytic answers: Beer-Lambert, 3D shadow geometry, penumbra of a line of
lights (similar triangles), and anti-aliasing that converges to a high-resolution reference."""

import numpy as np
import warp as wp
import pytest

import warp_mas as wm
from warp_mas.lights import line_lights
from warp_mas.rays import cell_centres

from devices import DEVICE


@pytest.mark.parametrize("shape, light", [((40, 56), (3.3, 20.7)), ((24, 20, 28), (2.2, 10.6, 5.1))])
@pytest.mark.parametrize("a", [0.02, 0.3])
def test_exact_mode_in_a_uniform_medium_is_beer_lambert(shape, light, a):
    grid = np.zeros(shape + (3,), np.float32)
    grid[...] = (a, a / 2, 0.0)
    scene = wm.Scene(grid, [wm.PointLight(light)])
    shading = wm.propagate(scene, method="exact", device=DEVICE).shading
    distance = np.linalg.norm(cell_centres(shape) - np.array(light), axis=-1)
    np.testing.assert_allclose(shading[..., 0], (1 - a) ** distance, rtol=1e-4)
    np.testing.assert_allclose(shading[..., 1], (1 - a / 2) ** distance, rtol=1e-4)
    np.testing.assert_allclose(shading[..., 2], 1.0, rtol=1e-6)


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_opaque_box_umbra_in_3d(method):
    n = 40
    grid = np.zeros((n, n, n, 3), np.float32)
    grid[20:24, 14:26, 16:24] = 1.0  # z in [20, 24), y in [14, 26), x in [16, 24)
    light = np.array([36.5, 20.5, 20.5])  # above the box, at a cell centre
    lit = wm.propagate(wm.Scene(grid, [wm.PointLight(tuple(light))]), method=method, device=DEVICE).shading[..., 0] > 0
    c = cell_centres((n, n, n))
    below = c[..., 0] < 20
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (24.0 - light[0]) / (c[..., 0] - light[0])  # where the segment crosses the box top z = 24
        y = light[1] + t * (c[..., 1] - light[1])
        x = light[2] + t * (c[..., 2] - light[2])
    scale = (light[0] - c[..., 0]) / (light[0] - 24.0)
    with np.errstate(invalid="ignore"):
            margin = np.minimum.reduce([np.abs(y - 14), np.abs(y - 26), np.abs(x - 16), np.abs(x - 24)]) * scale
    shadow = below & (y > 14) & (y < 26) & (x > 16) & (x < 24)
    sure = below & (margin > 1.0)
    assert not lit[sure & shadow].any(), "light in the umbra"
    assert lit[sure & ~shadow].all(), "dark cells in the lit region beside the box"
    assert lit[c[..., 0] > 24].all()


def penumbra_width_2d(width: float, method: str) -> tuple[int, float]:
    """Measured and predicted penumbra width on a receiver row under a line of lights."""
    n, y_light, y_occ, x_edge, y_recv = 96, 2.5, 30, 40, 80
    grid = np.zeros((n, n, 3), np.float32)
    grid[y_occ:y_occ + 4, x_edge:] = 1.0  # its top-left corner (30, 40) shapes every shadow edge
    lights = line_lights((y_light, x_edge + 1.0), (y_light, x_edge + 1.0 + width), count=33)  # right of the edge
    shading = wm.propagate(wm.Scene(grid, lights), method=method, device=DEVICE).shading[y_recv, :, 0]
    partial = int(np.count_nonzero((shading > 1e-6) & (shading < 1 - 1e-6)))
    k = (y_recv + 0.5 - y_light) / (y_occ - y_light)  # similar triangles
    return partial, width * (k - 1)


@pytest.mark.parametrize("width", [4.0, 8.0, 16.0])
def test_line_of_lights_penumbra_follows_similar_triangles(width):
    measured, predicted = penumbra_width_2d(width, "exact")
    assert abs(measured - predicted) <= 1.0, (measured, predicted)


def test_penumbra_widens_with_the_light_line_bresenham():
    widths = [penumbra_width_2d(w, "bresenham")[0] for w in (4.0, 8.0, 16.0)]
    predicted = [penumbra_width_2d(w, "exact")[1] for w in (4.0, 8.0, 16.0)]
    assert widths[0] < widths[1] < widths[2]
    for m, p in zip(widths, predicted):
        assert abs(m - p) <= 2.0, (m, p)  # Bresenham's rays stray up to half a cell each side


def test_line_of_lights_penumbra_in_3d():
    n, z_light, z_occ, z_recv = 48, 45.5, 30.0, 4
    grid = np.zeros((n, n, n, 3), np.float32)
    grid[26:30, :, 20:] = 1.0  # a slab whose edge x = 20 runs along y; its top is z = 30
    width = 8.0
    lights = line_lights((z_light, 24.0, 21.0), (z_light, 24.0, 21.0 + width), count=33)
    shading = wm.propagate(wm.Scene(grid, lights), method="exact", device=DEVICE).shading[z_recv, 24, :, 0]
    partial = np.count_nonzero((shading > 1e-6) & (shading < 1 - 1e-6))
    k = (z_light - (z_recv + 0.5)) / (z_light - z_occ)
    assert abs(partial - width * (k - 1)) <= 1.0


def box_average(image: np.ndarray, factor: int) -> np.ndarray:
    h, w = image.shape[0] // factor, image.shape[1] // factor
    return image.reshape(h, factor, w, factor, -1).mean(axis=(1, 3))


def test_anti_aliasing_error_falls_with_samples():
    """Sub-cell samples converge to the cell average of a high-resolution reference."""
    n, factor = 32, 8
    coarse = np.zeros((n, n, 3), np.float32)
    coarse[12:15, 9:20] = 1.0
    coarse[20:26, 18:30] = (0.3, 0.2, 0.1)
    light = (2.3, 5.7)
    fine = np.repeat(np.repeat(coarse, factor, axis=0), factor, axis=1)
    # a semi-opaque cell of the fine grid absorbs over a 1/factor length: same extinction per unit
    semi = (fine > 0) & (fine < 1)
    fine[semi] = 1 - (1 - fine[semi]) ** (1 / factor)
    fine_light = (light[0] * factor, light[1] * factor)
    reference = wm.propagate(wm.Scene(fine, [wm.PointLight(fine_light)]), method="exact", device=DEVICE).shading
    reference = box_average(reference, factor)
    errors = []
    for samples in (1, 4, 16, 64):
        res = wm.propagate(wm.Scene(coarse, [wm.PointLight(light)]), method="exact", samples=samples, device=DEVICE)
        errors.append(float(np.abs(res.shading - reference).mean()))
    assert errors[0] > errors[1] > errors[2] > errors[3], errors
    assert errors[3] < 0.25 * errors[0], errors


@pytest.mark.parametrize("shape", [(200, 260), (70, 50, 90)])
def test_exact_march_jumps_across_cubes_of_empty_bricks_bit_for_bit(shape):
    """A sparse scene whose empty space spans several bricks: marching with the brick distance
    field (jumps across whole cubes of empty bricks), with every empty brick at distance 1 (one
    brick a jump) and with no empty brick (every cell) gives the same records, bit for bit."""
    from warp_mas.blackboard import Blackboard
    from warp_mas.device_scene import DeviceScene
    from warp_mas.propagate import cast_exact

    rng = np.random.default_rng(11)
    grid = np.zeros(shape + (3,), np.float32)
    for _ in range(4):  # a few small absorbers far apart: wide empty cubes between them
        lo = rng.integers(0, np.array(shape) - 3)
        grid[tuple(slice(int(a), int(a) + 3) for a in lo)] = rng.choice([1.0, 0.4]) * rng.uniform(0.3, 1.0, 3)
    light = tuple(float(v) for v in rng.uniform(0.5, np.array(shape) - 0.5))
    scene = wm.Scene(grid, [wm.PointLight(light)])
    boards = []
    for variant in ("distance", "one brick", "every cell"):
        ds = DeviceScene(scene, DEVICE)
        field = ds.bricks.numpy()
        if variant == "distance":
            assert field.max() >= 4, "the scene should have cubes of empty bricks"
        elif variant == "one brick":
            ds._bricks = wp.array(np.minimum(field, 1), dtype=wp.uint8, device=ds.device)
        else:
            ds._bricks = wp.zeros_like(ds.bricks)
        board = Blackboard(1, scene.shape, ds.device, floating=True)
        cast_exact(ds, board, ds.all_cells, 1)
        boards.append(board.records.numpy())
    np.testing.assert_array_equal(boards[0], boards[2])
    np.testing.assert_array_equal(boards[1], boards[2])


@pytest.mark.parametrize("samples", [1, 3])
def test_exact_march_skips_empty_bricks_without_changing_the_result(samples):
    """Jumping across bricks of empty cells only skips additions of 0: the result equals a
    march that visits every cell, on a sparse scene with objects across bricks, bit for bit."""
    from warp_mas.blackboard import Blackboard
    from warp_mas.device_scene import DeviceScene
    from warp_mas.propagate import cast_exact, shade

    rng = np.random.default_rng(3)
    shape = (37, 29, 45)
    grid = np.zeros(shape + (3,), np.float32)
    for _ in range(12):  # small boxes scattered over many bricks, some opaque, some tinted
        lo = rng.integers(0, np.array(shape) - 4)
        size = rng.integers(1, 5, size=3)
        grid[lo[0]:lo[0] + size[0], lo[1]:lo[1] + size[1], lo[2]:lo[2] + size[2]] = rng.choice(
            [1.0, 0.3, 0.05]) * rng.uniform(0.2, 1.0, 3)
    lights = [wm.PointLight((36.2, 3.3, 40.1)), wm.PointLight((0.4, 28.5, 0.7))]
    scene = wm.Scene(grid, lights)
    skipping = wm.propagate(scene, method="exact", samples=samples, device=DEVICE)
    assert 0 < skipping.device_shading.shape[0]
    every_cell = DeviceScene(scene, DEVICE)
    assert (every_cell.bricks.numpy() > 0).any(), "the scene should have empty bricks"
    every_cell._bricks = wp.zeros_like(every_cell.bricks)  # pretend every brick absorbs
    board = Blackboard(2, scene.shape, every_cell.device, floating=True)
    cast_exact(every_cell, board, every_cell.all_cells, samples)
    _, shading = shade(every_cell, board, "mean")
    np.testing.assert_array_equal(skipping.blackboard.records.numpy()[..., 3], board.records.numpy()[..., 3])
    # crossings come from their plane index, so a jump lands on the very floats the walk reaches
    np.testing.assert_array_equal(skipping.shading, shading.numpy().reshape(skipping.shading.shape))
