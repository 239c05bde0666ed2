"""Light groups expand to the right number of point lights, in the right places."""

import math

import numpy as np
import pytest

from warp_mas.lights import (GOLDEN_ANGLE, circle_lights, disk_lights, line_lights, plane_basis, rect_lights,
                             sphere_lights)
from warp_mas.scene import PointLight


def positions(lights):
    return np.array([light.position for light in lights])


def test_line_count_endpoints_and_spacing():
    lights = line_lights((2.5, 20.5), (2.5, 76.5), 17)
    p = positions(lights)
    assert len(lights) == 17
    assert np.allclose(p[0], (2.5, 20.5)) and np.allclose(p[-1], (2.5, 76.5))
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert np.allclose(steps, 56 / 16)


def test_line_single_light_is_the_midpoint_and_3d_works():
    assert positions(line_lights((0, 0), (10, 4), 1)).tolist() == [[5.0, 2.0]]
    p = positions(line_lights((1, 1, 1), (1, 9, 17), 5))
    assert p.shape == (5, 3) and np.allclose(p[2], (1, 5, 9))


def test_group_properties_are_shared():
    lights = line_lights((0, 0), (1, 1), 3, color=(1, 0.5, 0.25), intensity=2.0, falloff="inverse_square")
    assert all(isinstance(l, PointLight) for l in lights)
    assert {(l.color, l.intensity, l.falloff) for l in lights} == {((1.0, 0.5, 0.25), 2.0, "inverse_square")}


def test_circle_ring_even_angles():
    c, r, n = np.array([50.0, 60.0]), 10.0, 12
    p = positions(circle_lights(tuple(c), r, n))
    assert p.shape == (n, 2)
    assert np.allclose(np.linalg.norm(p - c, axis=1), r)
    assert np.allclose(p[0], (50.0, 70.0))  # angle 0 points along +x
    assert np.allclose(p[n // 4], (60.0, 60.0))  # a quarter turn later: +y
    chords = np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1)
    assert np.allclose(chords, 2 * r * math.sin(math.pi / n))


def test_circle_phase_and_filled():
    p = positions(circle_lights((0, 0), 2, 4, phase_deg=90))
    assert np.allclose(p[0], (2, 0))
    filled = positions(circle_lights((20, 20), 8, 40, filled=True))
    d = np.linalg.norm(filled - 20, axis=1)
    assert len(filled) == 40 and d.max() <= 8 + 1e-9 and d.min() < 2
    assert np.allclose(positions(circle_lights((3, 4), 5, 1, filled=True)), [(3, 4)])


def test_disk_lights_fill_a_flat_disk():
    c = np.array([40.0, 32.0, 32.0])
    p = positions(disk_lights(tuple(c), 6, 16))
    assert p.shape == (16, 3)
    assert np.allclose(p[:, 0], 40.0)  # axis "z": a horizontal disk
    r = np.linalg.norm(p - c, axis=1)
    assert r.max() <= 6 and np.allclose(np.sort(r), 6 * np.sqrt((np.arange(16) + 0.5) / 16))
    # spread out: no two lights closer than a fraction of the mean spacing
    d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(16) * 1e9
    assert d.min() > 0.5 * 6 * math.sqrt(math.pi / 16)
    assert np.array_equal(p, positions(disk_lights(tuple(c), 6, 16)))  # deterministic


def test_disk_lights_any_normal():
    n = np.array([1.0, 2.0, -0.5])
    c = np.array([10.0, 10.0, 10.0])
    p = positions(disk_lights(tuple(c), 3, 9, axis=tuple(n)))
    assert np.allclose((p - c) @ n, 0.0)
    assert np.allclose(positions(disk_lights((5, 5, 5), 2, 1)), [(5, 5, 5)])
    assert np.allclose(positions(disk_lights((5, 5, 5), 2, 8, axis="x"))[:, 2], 5)


def test_plane_basis_is_orthonormal():
    for normal in ("z", "y", "x", (1, 1, 1), (0.2, -3, 0.7)):
        u, v = plane_basis(normal)
        n = np.array({"z": (1, 0, 0), "y": (0, 1, 0), "x": (0, 0, 1)}.get(normal, normal), float)
        n /= np.linalg.norm(n)
        assert np.allclose([u @ u, v @ v, u @ v, u @ n, v @ n], [1, 1, 0, 0, 0])
    u, v = plane_basis("z")
    assert np.allclose(u, (0, 1, 0)) and np.allclose(v, (0, 0, 1))
    with pytest.raises(ValueError):
        plane_basis((0, 0, 0))
    with pytest.raises(ValueError):
        plane_basis("w")


def test_rect_lights_grid_and_corners():
    c = np.array([58.5, 32.0, 32.0])
    u, v = np.array([0, 8.0, 0]), np.array([0, 0, 8.0])
    p = positions(rect_lights(tuple(c), tuple(u), tuple(v), counts=(4, 3)))
    assert p.shape == (12, 3)
    corners = {tuple(c + s * u + t * v) for s in (-1, 1) for t in (-1, 1)}
    assert corners <= {tuple(q) for q in p}
    assert np.allclose(sorted(set(p[:, 1])), 32 + 8 * np.linspace(-1, 1, 4))
    assert np.allclose(sorted(set(p[:, 2])), 32 + 8 * np.linspace(-1, 1, 3))
    assert np.allclose(positions(rect_lights(tuple(c), tuple(u), tuple(v), (1, 1))), [c])


def test_sphere_lights_lie_on_the_sphere():
    c = np.array([20.0, 20.0, 20.0])
    p = positions(sphere_lights(tuple(c), 5, 50))
    assert p.shape == (50, 3) and np.allclose(np.linalg.norm(p - c, axis=1), 5)
    assert abs(p.mean(axis=0) - c).max() < 0.3
    assert len(sphere_lights((5, 5), 2, 6)) == 6  # 2D: a ring
    assert GOLDEN_ANGLE == pytest.approx(2.39996, abs=1e-4)


@pytest.mark.parametrize("call, exc", [
    (lambda: line_lights((0, 0), (1, 1), 0), ValueError),
    (lambda: line_lights((0, 0), (1, 1), 2.0), TypeError),
    (lambda: line_lights((0, 0), (1, 1, 1), 2), ValueError),
    (lambda: circle_lights((0, 0), -1, 4), ValueError),
    (lambda: circle_lights((0, 0, 0), 1, 4), ValueError),
    (lambda: disk_lights((0, 0), 1, 4), ValueError),
    (lambda: rect_lights((0, 0, 0), (1, 0, 0), (0, 1, 0), counts=(0, 2)), ValueError),
    (lambda: rect_lights((0, 0, 0), (1, 0, 0), (0, 1, 0), counts=4), TypeError),
    (lambda: line_lights((0, 0), (1, 1), 2, falloff="cubic"), ValueError),
    (lambda: line_lights((0, 0), (1, 1), 2, intensity=-1), ValueError),
])
def test_bad_arguments(call, exc):
    with pytest.raises(exc):
        call()
