"""Shapes rasterise as their geometry says: cell-centre rule, clipping, translation, order."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from PIL import Image

from warp_mas.objects import (Box, Cylinder, Disk, MaskObject, Polygon, Sphere, VoxelObject, as_material,
                              load_mask, rasterize)

GREY = (0.5, 0.5, 0.5)


def covered(obj, shape):
    return obj.mask(shape)


# --------------------------------------------------------------------------- boxes


def test_box_2d_cell_count_and_position():
    m = covered(Box((2, 3), (10, 13)), (32, 32))
    assert m.sum() == 8 * 10
    assert m[2:10, 3:13].all()
    assert not m[:2].any() and not m[10:].any() and not m[:, :3].any() and not m[:, 13:].any()


def test_box_3d_cell_count():
    m = covered(Box((1, 2, 3), (5, 7, 12)), (16, 16, 16))
    assert m.sum() == 4 * 5 * 9
    assert m[1:5, 2:7, 3:12].all()


def test_box_uses_cell_centres_half_open():
    # centres 2.5 and 3.5 lie in [2.5, 4.5); 4.5 does not
    m = covered(Box((2.5, 0), (4.5, 1)), (8, 4))
    assert np.flatnonzero(m[:, 0]).tolist() == [2, 3]
    # a box that holds no cell centre paints nothing
    assert covered(Box((2.6, 0.6), (3.4, 1.4)), (8, 4)).sum() == 0


def test_box_rejects_empty_extent():
    with pytest.raises(ValueError, match="max"):
        Box((2, 2), (2, 5))


# --------------------------------------------------------------------------- disks and spheres


@pytest.mark.parametrize("radius", [5, 12.5, 30])
def test_disk_area(radius):
    m = covered(Disk((50, 50), radius), (100, 100))
    assert abs(m.sum() - math.pi * radius ** 2) <= 1.5 * radius


def test_disk_is_symmetric_about_a_cell_centre():
    m = covered(Disk((10.5, 10.5), 4), (21, 21))
    assert m[10, 10] and m[14, 10] and m[10, 6] and not m[15, 10]
    assert np.array_equal(m, m[::-1]) and np.array_equal(m, m[:, ::-1]) and np.array_equal(m, m.T)


@pytest.mark.parametrize("radius", [6, 12])
def test_sphere_volume(radius):
    m = covered(Sphere((20, 20, 20), radius), (40, 40, 40))
    expected = 4.0 / 3.0 * math.pi * radius ** 3
    assert abs(m.sum() - expected) / expected < 0.04


def test_disk_and_sphere_reject_wrong_dimension_and_radius():
    with pytest.raises(ValueError):
        Disk((1, 2, 3), 2)
    with pytest.raises(ValueError):
        Sphere((1, 2), 2)
    with pytest.raises(ValueError, match="radius"):
        Disk((1, 2), -1)
    with pytest.raises(TypeError):
        Disk((1, 2), "3")


# --------------------------------------------------------------------------- polygons


def test_polygon_square_equals_box():
    square = Polygon([(4, 4), (4, 12), (12, 12), (12, 4)])
    assert np.array_equal(covered(square, (16, 16)), covered(Box((4, 4), (12, 12)), (16, 16)))


def test_polygon_triangle_area():
    tri = Polygon([(0, 0), (0, 100), (100, 0)])
    assert abs(covered(tri, (128, 128)).sum() - 5000) < 110


def test_polygon_concave_l_shape():
    l_shape = Polygon([(0, 0), (0, 10), (4, 10), (4, 4), (10, 4), (10, 0)])
    m = covered(l_shape, (12, 12))
    assert m.sum() == 4 * 10 + 6 * 4
    assert not m[6, 6]


def test_polygon_even_odd_rule_makes_holes():
    # a pentagram: the inner pentagon is crossed twice, so it is outside
    c, r = np.array([50.0, 50.0]), 40.0
    angles = np.radians(-90 + 144 * np.arange(5))
    star = Polygon([tuple(c + r * np.array([math.sin(a), math.cos(a)])) for a in angles])
    m = covered(star, (100, 100))
    assert not m[50, 50]
    assert m.sum() > 500


def test_polygon_needs_three_points():
    with pytest.raises(ValueError, match="3 points"):
        Polygon([(0, 0), (1, 1)])


# --------------------------------------------------------------------------- cylinders


def test_cylinder_axis_aligned_volume_and_caps():
    cyl = Cylinder((4, 16, 16), (20, 16, 16), 6)
    m = covered(cyl, (32, 32, 32))
    disk_cells = covered(Disk((16, 16), 6), (32, 32)).sum()
    assert m.sum() == 16 * disk_cells
    assert m[4:20].any(axis=(1, 2)).all()
    assert not m[:4].any() and not m[20:].any()


def test_cylinder_any_direction():
    a, b, r = (6.0, 8.0, 10.0), (34.0, 30.0, 28.0), 4.0
    m = covered(Cylinder(a, b, r), (40, 40, 40))
    expected = math.pi * r ** 2 * float(np.linalg.norm(np.subtract(b, a)))
    assert abs(m.sum() - expected) / expected < 0.05
    assert np.array_equal(m, covered(Cylinder(b, a, r), (40, 40, 40)))
    lo, hi = Cylinder(a, b, r).bounds()
    cells = np.argwhere(m) + 0.5
    assert (cells >= lo - 1e-9).all() and (cells <= hi + 1e-9).all()


def test_cylinder_needs_an_axis():
    with pytest.raises(ValueError, match="differ"):
        Cylinder((1, 1, 1), (1, 1, 1), 2)


# --------------------------------------------------------------------------- translation, clipping, order


@pytest.mark.parametrize("obj", [Box((3, 4), (9, 12)), Disk((10, 10), 5), Polygon([(2, 2), (2, 12), (12, 7)])])
def test_translation_by_whole_cells_shifts_the_mask(obj):
    shape = (32, 32)
    moved = obj.translated((5, 7))
    assert np.array_equal(covered(moved, shape), np.roll(covered(obj, shape), (5, 7), axis=(0, 1)))
    lo, hi = obj.bounds()
    lo2, hi2 = moved.bounds()
    assert np.allclose(lo2 - lo, (5, 7)) and np.allclose(hi2 - hi, (5, 7))


@settings(max_examples=60, deadline=None)
@given(cy=st.integers(-80, 160), cx=st.integers(-80, 160), r=st.integers(2, 60), dy=st.integers(-30, 30),
       dx=st.integers(-30, 30))
def test_clipping_agrees_with_a_larger_grid(cy, cx, r, dy, dx):
    # painting into a small grid is the small grid's window of painting into a big one
    # (quarter-cell values keep the arithmetic exact)
    cy, cx, r = cy / 4, cx / 4, r / 4
    disk = Disk((cy, cx), r).translated((dy, dx))
    big = disk.translated((64, 64)).mask((160, 160))
    assert np.array_equal(disk.mask((24, 32)), big[64:88, 64:96])


def test_translated_returns_a_copy():
    box = Box((0, 0, 0), (2, 2, 2))
    moved = box.translated((1, 1, 1))
    assert box.min == (0.0, 0.0, 0.0) and moved.min == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        box.translated((1, 1))


def test_partial_and_total_clipping():
    assert covered(Box((-5, -5), (3, 4)), (10, 10)).sum() == 3 * 4
    assert covered(Box((20, 20), (30, 30)), (10, 10)).sum() == 0
    assert covered(Disk((-100, 5), 3), (10, 10)).sum() == 0
    assert covered(Sphere((0, 0, 0), 4), (10, 10, 10)).sum() == covered(Sphere((0, 0, 0), 4), (20, 20, 20))[:10, :10, :10].sum()
    grid = rasterize([Disk((500, 500), 50), Box((-1e9, -1e9), (1e9, 1e9), GREY)], (8, 8))
    assert np.all(grid == 0.5)


def test_later_objects_overwrite_earlier_ones():
    grid = rasterize([Box((0, 0), (10, 10), (0.2, 0.3, 0.4)), Disk((5.5, 5.5), 2, (1, 1, 1)),
                      Disk((5.5, 5.5), 1, (0, 0, 0))], (10, 10), background=(0.1, 0.1, 0.1))
    assert grid.dtype == np.float32 and grid.shape == (10, 10, 3)
    assert np.allclose(grid[5, 5], 0.0)
    assert np.allclose(grid[5, 7], 1.0)
    assert np.allclose(grid[0, 0], (0.2, 0.3, 0.4))


def test_rasterize_background_and_validation():
    grid = rasterize([], (4, 5, 6), background=(0.1, 0.2, 0.3))
    assert grid.shape == (4, 5, 6, 3) and np.allclose(grid[..., 2], 0.3)
    with pytest.raises(ValueError, match="2D"):
        rasterize([Disk((1, 1), 1)], (4, 4, 4))
    with pytest.raises(ValueError):
        rasterize([], (4, 0))
    with pytest.raises(ValueError):
        rasterize([], (4, 4), background=(2, 0, 0))


def test_rasterize_into_checks_the_grid():
    with pytest.raises(ValueError):
        Sphere((1, 1, 1), 1).rasterize_into(np.zeros((4, 4, 3), np.float32))


def test_material_validation():
    assert as_material([0, 0.5, 1]) == (0.0, 0.5, 1.0)
    with pytest.raises(ValueError):
        Box((0, 0), (1, 1), material=(1.5, 0, 0))
    with pytest.raises(ValueError):
        Box((0, 0), (1, 1), material=(0, 0))
    with pytest.raises(TypeError):
        Box((0, 0), (1, 1), material="glass")


# --------------------------------------------------------------------------- masks and voxels


def test_mask_object_placement_and_clipping():
    data = np.zeros((4, 6), bool)
    data[1:3, 2:5] = True
    m = MaskObject(data, origin=(10, 20)).mask((32, 32))
    assert m.sum() == 6 and m[11:13, 22:25].all()
    clipped = MaskObject(data, origin=(30, 29)).mask((32, 32))
    assert clipped.sum() == 1 * 1  # only data[1, 2] lands at (31, 31)
    assert MaskObject(data, origin=(-2, 0)).mask((32, 32)).sum() == 3
    moved = MaskObject(data, origin=(10, 20)).translated((1, -2))
    assert moved.origin == (11.0, 18.0)
    assert np.array_equal(moved.mask((32, 32)), np.roll(m, (1, -2), axis=(0, 1)))


def test_mask_from_png_dark_pixels_are_inside(tmp_path):
    pixels = np.full((8, 10), 255, np.uint8)
    pixels[2:5, 3:7] = 0      # black: inside
    pixels[6, 0] = 100        # dark grey (0.39 < 0.5): inside
    pixels[7, 9] = 200        # light grey: outside
    path = tmp_path / "shape.png"
    Image.fromarray(pixels, "L").save(path)
    obj = MaskObject.from_file(path, origin=(1, 1), material=GREY)
    assert obj.source == str(path)
    assert obj.mask((16, 16)).sum() == 12 + 1
    assert obj.mask((16, 16))[3:6, 4:8].all()
    assert load_mask(path, threshold=0.3).sum() == 12
    assert load_mask(path, invert=True).sum() == 80 - 13


def test_mask_from_png_alpha(tmp_path):
    rgba = np.zeros((4, 4, 4), np.uint8)  # black everywhere ...
    rgba[..., 3] = 255
    rgba[0, :, 3] = 0                      # ... but the first row is transparent
    path = tmp_path / "alpha.png"
    Image.fromarray(rgba, "RGBA").save(path)
    assert load_mask(path).sum() == 12


def test_mask_from_npy_bool_and_density(tmp_path):
    np.save(tmp_path / "m.npy", np.eye(5, dtype=np.uint8))
    assert load_mask(tmp_path / "m.npy").dtype == bool
    density = np.zeros((3, 3), np.float32)
    density[1, 1], density[0, 0] = 0.5, 1.0
    np.save(tmp_path / "d.npy", density)
    obj = MaskObject.from_file(tmp_path / "d.npy", material=(0.8, 0.4, 0.2))
    assert obj.is_density
    grid = rasterize([Box((0, 0), (3, 3), (0.1, 0.1, 0.1)), obj], (3, 3))
    assert np.allclose(grid[1, 1], (0.4, 0.2, 0.1))
    assert np.allclose(grid[0, 0], (0.8, 0.4, 0.2))
    assert np.allclose(grid[2, 2], 0.1)  # zero density leaves the grid alone


def test_load_mask_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_mask(tmp_path / "missing.png")
    np.save(tmp_path / "three.npy", np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="3D"):
        load_mask(tmp_path / "three.npy", ndim=2)
    np.save(tmp_path / "bad.npy", np.full((2, 2), 1.5))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        load_mask(tmp_path / "bad.npy")
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(ValueError, match="npy"):
        load_mask(tmp_path / "x.txt")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="cannot read"):
        load_mask(tmp_path / "broken.png")


def test_voxel_object_mask_and_density(tmp_path):
    vox = np.zeros((4, 4, 4), bool)
    vox[1:3, 1:3, 1:3] = True
    obj = VoxelObject(vox, origin=(2, 3, 4), material=GREY)
    assert obj.ndim == 3 and obj.mask((10, 10, 10)).sum() == 8
    assert obj.mask((10, 10, 10))[3:5, 4:6, 5:7].all()
    density = np.linspace(0, 1, 8, dtype=np.float64).reshape(2, 2, 2)
    np.save(tmp_path / "d.npy", density)
    grid = rasterize([VoxelObject.from_file(tmp_path / "d.npy", material=(1, 1, 1))], (2, 2, 2))
    assert np.allclose(grid[..., 0], density)
    with pytest.raises(ValueError):
        VoxelObject(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        MaskObject(np.zeros((2, 2, 2)))


def test_objects_know_their_dimension():
    assert Box((0, 0), (1, 1)).ndim == 2 and Box((0, 0, 0), (1, 1, 1)).ndim == 3
    assert Disk((0, 0), 1).ndim == 2 and Polygon([(0, 0), (0, 1), (1, 0)]).ndim == 2
    assert Sphere((0, 0, 0), 1).ndim == 3 and Cylinder((0, 0, 0), (1, 0, 0), 1).ndim == 3


# ----------------------------------------------------------------------------- hostile input


def test_16_bit_masks_are_read_at_their_depth(tmp_path):
    from PIL import Image

    from warp_mas.objects import load_mask

    raw = np.array([[0, 1000, 20000, 32767], [32769, 40000, 60000, 65535]], dtype=np.uint16)
    Image.fromarray(raw).save(tmp_path / "m16.png")
    with Image.open(tmp_path / "m16.png") as image:
        assert image.mode.startswith("I")  # really a 16-bit file
    expected = raw.astype(np.float64) / 65535.0 < 0.5  # dark (below half of 16-bit white) is inside
    np.testing.assert_array_equal(load_mask(tmp_path / "m16.png"), expected)
    np.testing.assert_array_equal(load_mask(tmp_path / "m16.png", threshold=0.3), raw / 65535.0 < 0.3)
    np.testing.assert_array_equal(load_mask(tmp_path / "m16.png", invert=True), ~expected)


def test_8_bit_masks_are_unchanged(tmp_path):
    from PIL import Image

    from warp_mas.objects import load_mask

    raw = np.array([[0, 127, 128, 255]], dtype=np.uint8)
    Image.fromarray(raw).save(tmp_path / "m8.png")
    np.testing.assert_array_equal(load_mask(tmp_path / "m8.png"), raw / 255.0 < 0.5)


@pytest.mark.parametrize("make", [
    lambda: Disk(center=(4, 4), radius=1e300),
    lambda: Disk(center=(1e300, 4), radius=2),
    lambda: Sphere(center=(4, 4, 4), radius=1e300),
    lambda: Cylinder(start=(-1e300, 4, 4), end=(1e300, 4, 4), radius=2),
    lambda: Box(min=(0, 0), max=(1e300, 4)),
    lambda: Polygon(points=[(0, 0), (1e300, 1), (1, 5)]),
    lambda: Box(min=(0, 0), max=(2, 4)).translated((1e300, 0)),
], ids=["disk radius", "disk centre", "sphere radius", "cylinder", "box", "polygon", "offset"])
def test_coordinates_beyond_the_limit_are_value_errors(make):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"1e\+300"):
            make()


def test_shapes_at_the_coordinate_limit_rasterise_without_overflow():
    import warnings

    from warp_mas.objects import MAX_COORDINATE

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Disk(center=(4, 4), radius=MAX_COORDINATE).mask((3, 3)).all()
        far = Cylinder(start=(-MAX_COORDINATE, 1.5, 1.5), end=(MAX_COORDINATE, 1.5, 1.5), radius=1)
        mask = far.mask((3, 3, 3))
    assert mask[:, 1, 1].all() and not mask[:, 0, 0].any()
