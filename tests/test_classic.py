"""The classic comparison methods: 2D shadow mapping and shadow volumes."""

import numpy as np
import pytest

from warp_mas.classic import (depth_map, occluder_mask, shadow_map, shadow_map_visibility, shadow_volume,
                              shadow_volume_visibility)
from warp_mas.result import Result
from warp_mas.scene import PointLight, Scene


def make_scene(absorption, *positions, **light_args):
    return Scene(absorption=absorption, lights=[PointLight(position=p, **light_args) for p in positions])


def box_grid(shape, y0, y1, x0, x1, value=1.0):
    grid = np.zeros(tuple(shape) + (3,), np.float32)
    grid[y0:y1, x0:x1] = value
    return grid


def analytic_box_visibility(shape, box, light):
    """Lit cells for one axis-aligned box ``[y0, y1) x [x0, x1)`` of cells, from the geometry of
    the rectangle alone: an empty cell is lit when the segment from the light to its centre
    misses the open rectangle; a box cell is lit when that segment enters the rectangle inside
    the cell itself (the front face)."""
    y0, y1, x0, x1 = (float(v) for v in box)
    ly, lx = light
    cy, cx = np.meshgrid(np.arange(shape[0]) + 0.5, np.arange(shape[1]) + 0.5, indexing="ij")
    t_in, t_out = np.zeros(shape), np.ones(shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, c, lo, hi in ((ly, cy, y0, y1), (lx, cx, x0, x1)):
            d = c - p
            a, b = (lo - p) / d, (hi - p) / d
            a, b = np.minimum(a, b), np.maximum(a, b)
            parallel = d == 0
            a = np.where(parallel, np.where((lo < p) & (p < hi), -np.inf, np.inf), a)
            b = np.where(parallel, np.where((lo < p) & (p < hi), np.inf, -np.inf), b)
            t_in, t_out = np.maximum(t_in, a), np.minimum(t_out, b)
    hits = t_out > t_in
    in_box = (cy > y0) & (cy < y1) & (cx > x0) & (cx < x1)
    with np.errstate(invalid="ignore"):  # inf * 0 where the segment misses the box
        ey, ex = ly + t_in * (cy - ly), lx + t_in * (cx - lx)
    entry_in_own_cell = (np.abs(ey - cy) <= 0.5) & (np.abs(ex - cx) <= 0.5)
    return np.where(in_box, entry_in_own_cell, ~hits)


def point_behind_box(py, px, box, light):
    """Whether the segment from the light to points ``(py, px)`` meets the open rectangle."""
    y0, y1, x0, x1 = (float(v) for v in box)
    t_in, t_out = np.zeros(np.shape(py)), np.ones(np.shape(py))
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q, lo, hi in ((light[0], py, y0, y1), (light[1], px, x0, x1)):
            d = q - p
            a, b = (lo - p) / d, (hi - p) / d
            t_in, t_out = np.maximum(t_in, np.minimum(a, b)), np.minimum(t_out, np.maximum(a, b))
    return t_out > t_in


def within_one_bin_of_shadow(cells, box, light, width, samples=65):
    """Whether turning each cell centre about the light by at most ``width`` radians brings it
    into the box's shadow: what a bin of that width can do to it."""
    ly, lx = light
    dy, dx = cells[:, 0] + 0.5 - ly, cells[:, 1] + 0.5 - lx
    turn = np.linspace(-width, width, samples)[:, None]
    py = ly + dy * np.cos(turn) + dx * np.sin(turn)
    px = lx + dx * np.cos(turn) - dy * np.sin(turn)
    return point_behind_box(py, px, box, light).any(axis=0)


def brute_force_visibility(occ, light):
    """Segment against every other occluder's open square, one at a time (slow; small grids)."""
    ny, nx = occ.shape
    lit = np.ones((ny, nx), bool)
    for y in range(ny):
        for x in range(nx):
            c = (y + 0.5, x + 0.5)
            for i, j in np.argwhere(occ):
                if (i, j) == (y, x):
                    continue
                t0, t1 = 0.0, 1.0
                for p, q, lo in ((light[0], c[0], i), (light[1], c[1], j)):
                    d = q - p
                    if d == 0:
                        t0, t1 = (t0, t1) if lo < p < lo + 1 else (1.0, 0.0)
                    else:
                        a, b = sorted(((lo - p) / d, (lo + 1 - p) / d))
                        t0, t1 = max(t0, a), min(t1, b)
                if t1 - t0 > 1e-12:
                    lit[y, x] = False
                    break
    return lit


BOX = (20, 26, 14, 30)  # rows y0:y1, columns x0:x1
LIGHTS = [(4.5, 22.5), (3.5, 5.5), (10.0, 40.0), (23.0, 3.25), (45.5, 44.5), (30.0, 22.0)]


# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("method", [shadow_map, shadow_volume])
def test_empty_grid_is_fully_lit(method):
    scene = make_scene(np.zeros((16, 24, 3), np.float32), (3.5, 4.5), (12.0, 20.0), color=(1.0, 0.5, 0.25),
                       intensity=2.0)
    result = method(scene)
    assert result.shading.shape == (16, 24, 3) and result.shading.dtype == np.float32
    assert result.per_light.shape == (2, 16, 24, 3) and result.per_light.dtype == np.float32
    assert result.visibility.all()
    np.testing.assert_array_equal(result.shading, np.broadcast_to(np.float32([2.0, 1.0, 0.5]), (16, 24, 3)))
    assert result.method == method.__name__ and result.blackboard is None
    assert isinstance(result, Result) and set(result.stats) >= {"seconds", "occluders"}
    if method is shadow_map:
        assert result.depth.shape == (2, 256) and np.isinf(result.depth).all()


@pytest.mark.parametrize("light", LIGHTS)
def test_shadow_volume_box_matches_analytic_shadow(light):
    occ = occluder_mask(box_grid((48, 48), *BOX))
    expected = analytic_box_visibility((48, 48), BOX, light)
    assert (~expected).sum() > 50  # the box casts a real shadow
    np.testing.assert_array_equal(shadow_volume_visibility(occ, light), expected)


def test_shadow_volume_lights_front_faces_only():
    occ = occluder_mask(box_grid((48, 48), *BOX))
    vis = shadow_volume_visibility(occ, (4.5, 22.5))  # straight above the box
    assert vis[20, 14:30].all()  # the top row faces the light
    assert not vis[21:26, 16:28].any()  # inside the box
    assert not vis[26:, 18:27].any()  # behind it


def test_shadow_volume_matches_brute_force_on_random_grids():
    rng = np.random.default_rng(7)
    for trial in range(12):
        occ = rng.random((9, 11)) < 0.25
        if trial % 3 == 0:
            light = (float(rng.integers(0, 9)), float(rng.integers(0, 11)))  # lattice points
        elif trial % 3 == 1:
            light = (rng.integers(0, 9) + 0.5, float(rng.integers(0, 11)))  # on cell edges
        else:
            light = (rng.uniform(0, 9), rng.uniform(0, 11))
        np.testing.assert_array_equal(shadow_volume_visibility(occ, light, max_pairs=37),
                                      brute_force_visibility(occ, light), err_msg=f"light {light}")


@pytest.mark.parametrize("resolution", [16, 64, 256])
@pytest.mark.parametrize("light", LIGHTS[:5])
def test_shadow_map_box_within_bin_aliasing(light, resolution):
    shape = (48, 48)
    occ = occluder_mask(box_grid(shape, *BOX))
    expected = analytic_box_visibility(shape, BOX, light)
    vis = shadow_map_visibility(occ, light, resolution)
    empty = ~occ
    # Every cell the geometry shadows is shadowed; each extra shadowed cell is within one bin
    # of the true shadow (at the silhouette, or in front of the box but deeper than the box's
    # nearest cell in its bin).
    assert not (vis & ~expected & empty).any()
    extra = np.argwhere(~vis & expected & empty)
    assert within_one_bin_of_shadow(extra, BOX, light, 2 * np.pi / resolution).all()
    # The box's inside is dark.
    y0, y1, x0, x1 = BOX
    assert not vis[y0 + 1:y1 - 1, x0 + 1:x1 - 1].any()


def test_shadow_map_aliasing_is_visible_and_shrinks_with_resolution():
    grid = box_grid((64, 64), 30, 34, 20, 28)
    grid[44:52, 40:43] = 1.0
    grid[20:22, 44:50] = 1.0
    occ = occluder_mask(grid)
    light = (5.5, 33.5)
    exact = shadow_volume_visibility(occ, light)
    mismatch = [int((shadow_map_visibility(occ, light, r) != exact).sum()) for r in (8, 32, 128, 512, 2048)]
    assert mismatch[0] > 200  # coarse maps alias visibly
    assert all(a > b for a, b in zip(mismatch, mismatch[1:])), mismatch
    assert mismatch[-1] < 0.01 * occ.size


def test_depth_map_holds_nearest_centre_distance():
    occ = np.zeros((9, 9), bool)
    occ[4, 7] = True  # straight along +x from the light
    occ[4, 8] = True  # behind it
    depth = depth_map(occ, (4.5, 4.5), resolution=8)
    assert depth[4] == pytest.approx(3.0)  # bin 4 of 8 starts at angle 0: [0, pi/4)
    assert depth[3] == pytest.approx(3.0)  # the cell spans a little below angle 0 too
    assert np.isinf(np.delete(depth, [3, 4])).all()
    # A light inside an occluder cell writes that cell into every bin.
    assert np.all(depth_map(occ, (4.5, 7.25), resolution=8) == pytest.approx(0.25))


@pytest.mark.parametrize("method", [shadow_map, shadow_volume])
def test_semi_opaque_is_treated_as_opaque(method):
    light = (4.5, 22.5)
    opaque = method(make_scene(box_grid((48, 48), *BOX), light))
    glass = method(make_scene(box_grid((48, 48), *BOX, value=(0.05, 0.3, 0.1)), light))
    np.testing.assert_array_equal(glass.visibility, opaque.visibility)
    np.testing.assert_array_equal(glass.shading, opaque.shading)
    assert (glass.shading[35:, 20:25] == 0).all()  # black shadow behind the glass
    # A threshold above the glass's absorption lets the light through.
    clear = method(make_scene(box_grid((48, 48), *BOX, value=(0.05, 0.3, 0.1)), light), occluder_threshold=0.5)
    assert clear.visibility.all()


def test_light_inside_an_opaque_cell():
    grid = np.ones((7, 7, 3), np.float32)
    vis = shadow_volume(make_scene(grid, (3.5, 3.5))).visibility[0]
    assert vis.sum() == 1 and vis[3, 3]
    vis = shadow_map(make_scene(grid, (3.5, 3.5))).visibility[0]
    assert vis.sum() == 1 and vis[3, 3]
    # A light in an empty pocket lights the pocket and the pocket's walls.
    grid[2:5, 2:5] = 0.0
    vis = shadow_volume(make_scene(grid, (3.5, 3.5))).visibility[0]
    assert vis[1:6, 1:6].all() and vis.sum() == 25
    # The shadow map lights the pocket and its walls' middles; a wall's corner cell is 0.6 cell
    # deeper than its neighbours in the same bins, more than the bias: shadow acne.
    vis = shadow_map(make_scene(grid, (3.5, 3.5))).visibility[0]
    assert vis[2:5, 2:5].all() and vis[1, 2:5].all() and vis[5, 2:5].all() and vis[2:5, 1].all()
    assert not vis[1, 1] and vis.sum() == 21
    assert shadow_map(make_scene(grid, (3.5, 3.5)), bias=0.75).visibility[0].sum() == 25


@pytest.mark.parametrize("method", [shadow_map, shadow_volume])
def test_mean_and_sum_combine(method):
    grid = box_grid((32, 32), 14, 18, 10, 20)
    scene = Scene(absorption=grid, lights=[PointLight(position=(3.5, 8.5), color=(1, 0, 0)),
                                           PointLight(position=(3.5, 24.5), color=(0, 1, 1), intensity=3.0)])
    mean, total = method(scene, combine="mean"), method(scene, combine="sum")
    assert mean.combine == "mean" and total.combine == "sum"
    np.testing.assert_array_equal(mean.per_light, total.per_light)
    np.testing.assert_allclose(mean.shading, mean.per_light.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(total.shading, total.per_light.sum(axis=0), rtol=1e-6)
    assert mean.per_light[1, 0, 0].tolist() == [0.0, 3.0, 3.0]
    shadowed_by_one = mean.visibility.sum(axis=0) == 1
    assert shadowed_by_one.any()  # the penumbra of the paper's composition


@pytest.mark.parametrize("method", [shadow_map, shadow_volume])
@pytest.mark.parametrize("falloff", ["none", "inverse", "inverse_square"])
def test_falloff(method, falloff):
    light = (2.5, 3.5)
    per_light = method(make_scene(np.zeros((8, 12, 3), np.float32), light, falloff=falloff, intensity=2.0)).per_light[0]
    r = np.hypot(5.5 - light[0], 9.5 - light[1])  # the centre of cell (5, 9)
    expected = {"none": 2.0, "inverse": 2.0 / r, "inverse_square": 2.0 / r ** 2}[falloff]
    assert per_light[5, 9, 0] == pytest.approx(expected, rel=1e-6)
    # The light's own cell: r = 0, clamped to half a cell.
    own = {"none": 2.0, "inverse": 4.0, "inverse_square": 8.0}[falloff]
    assert per_light[2, 3].tolist() == pytest.approx([own] * 3)


@pytest.mark.parametrize("resolution", [0, -4])
def test_bad_resolution(resolution):
    scene = make_scene(np.zeros((4, 4, 3), np.float32), (1.5, 1.5))
    with pytest.raises(ValueError, match=f"resolution.*{resolution}"):
        shadow_map(scene, resolution=resolution)
    with pytest.raises(TypeError, match="resolution"):
        shadow_map(scene, resolution=2.5)


@pytest.mark.parametrize("method", [shadow_map, shadow_volume])
def test_bad_arguments(method):
    scene = make_scene(np.zeros((4, 4, 3), np.float32), (1.5, 1.5))
    with pytest.raises(ValueError, match="combine.*'max'"):
        method(scene, combine="max")
    with pytest.raises(ValueError, match=r"occluder_threshold.*1\.5"):
        method(scene, occluder_threshold=1.5)
    volume = make_scene(np.zeros((3, 4, 5, 3), np.float32), (1.5, 1.5, 1.5))
    with pytest.raises(ValueError, match=r"scene must be 2D.*\(3, 4, 5\)"):
        method(volume)
    with pytest.raises(TypeError, match="scene"):
        method(np.zeros((4, 4, 3)))


def test_bad_bias():
    scene = make_scene(np.zeros((4, 4, 3), np.float32), (1.5, 1.5))
    with pytest.raises(ValueError, match="bias.*-1"):
        shadow_map(scene, bias=-1.0)
