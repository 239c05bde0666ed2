"""Diffuse interreflection against Mitsuba 3, a path tracer nobody here wrote (optional: skipped
when ``mitsuba`` is not installed; ``pip install mitsuba``).

The same voxel scenes become rectangles with two-sided ``diffuse`` BSDFs and a ``point``
emitter (``tests/mitsuba_voxels.py``). A point light cannot be hit by a ray, so Mitsuba's
``irradiancemeter`` probes see reflected light only: ``max_depth = N + 1`` gives the first N
orders of reflection, our ``indirect_shading`` (fluence rate at cell centres) and the reflected
part of ``surface_irradiance`` for ``bounces = N``. ``max_depth = 1`` gives 0 (checked).
The ``scalar_rgb`` variant is used: ``llvm_ad_rgb`` crashed in LLVM instruction selection
in a process that had loaded Warp's LLVM (measured with Mitsuba 3.9.1 and Warp 1.19).

Tolerances: the reference discretisation (every face on its own, ``cluster_theta=0``) is
checked per probe within 8% (12% in the two rooms; one dim, grazing-lit probe within 35%) and
5% in the mean; the measured Mitsuba noise at this sample
count is about 1-2% per probe, the model's own error 1-3% in the mean and up to about 10%
next to walls. The face tree used for large grids (``cluster_theta=0.3``) adds clustering
error (one visibility segment per cluster), checked in the mean only.
"""

import numpy as np
import pytest

import warp_mas as wm
from tests.devices import DEVICE

mitsuba = pytest.importorskip("mitsuba")
from tests.mitsuba_voxels import MitsubaProbes  # noqa: E402

SPP = 1 << 16


def cornell(n=16):
    a = np.zeros((n, n, n, 3), np.float32)
    al = np.zeros_like(a)

    def box(lo, hi, rgb):
        sl = tuple(slice(int(l), int(h)) for l, h in zip(lo, hi))
        a[sl], al[sl] = 1, rgb

    white = (0.73, 0.73, 0.73)
    box((0, 0, 0), (1, n, n), white)
    box((n - 1, 0, 0), (n, n, n), white)
    box((0, n - 1, 0), (n, n, n), white)
    box((0, 0, 0), (n, n, 1), (0.63, 0.065, 0.05))
    box((0, 0, n - 1), (n, n, n), (0.14, 0.45, 0.091))
    box((1, n * 8 // 16, n * 3 // 16), (n * 10 // 16, n * 12 // 16, n * 7 // 16), white)   # tall block
    box((1, n * 3 // 16, n * 9 // 16), (n * 5 // 16, n * 7 // 16, n * 13 // 16), white)   # short block
    light = wm.PointLight((n - 2.5, n / 2 + 0.5, n / 2 + 0.5), intensity=30.0 * (n / 16) ** 2, falloff="inverse_square")
    return wm.Scene(a, [light], albedo=al)


def two_rooms():
    """Two rooms joined by a low doorway in the wall x = 12; the light is in the left room, so
    most of the right room sees it only by reflection."""
    a = np.ones((12, 12, 24, 3), np.float32)
    a[1:-1, 1:-1, 1:-1] = 0
    a[1:-1, 1:-1, 12] = 1
    a[1:5, 4:8, 12] = 0  # the doorway
    al = np.full_like(a, 0.7)
    al[:, :, 12:] = (0.3, 0.7, 0.5)
    light = wm.PointLight((8.5, 6.5, 5.5), intensity=30.0, falloff="inverse_square")
    return wm.Scene(a, [light], albedo=al)


def probes(scene, result, cells, faces):
    """Our values at ``cells`` (fluence) and ``faces`` (code, cell): reflected light only."""
    reflected = result.surface_irradiance - result.surface_irradiance_direct
    return np.array([result.indirect_shading[c] for c in cells] + [reflected[k][c] for k, c in faces])


def face_geometry(code, cell):
    axis, side = code // 2, (1 if code % 2 else -1)
    centre = np.array(cell, float) + 0.5
    centre[axis] += 0.5 * side
    normal = np.zeros(3)
    normal[axis] = side
    return centre, normal


def compare(scene, cells, faces, bounces):
    light = scene.lights[0]
    mts = MitsubaProbes(scene.absorption, scene.albedo, light.position, light.intensity,
                        fluence_points=[np.array(c) + 0.5 for c in cells],
                        face_probes=[face_geometry(k, c) for k, c in faces], max_depth=bounces + 1,
                        variant="scalar_rgb")
    theirs, _ = mts.measure(SPP, seed=7)
    ref = probes(scene, wm.propagate(scene, method="exact", bounces=bounces, cluster_theta=0.0, device=DEVICE),
                 cells, faces)
    tree = probes(scene, wm.propagate(scene, method="exact", bounces=bounces, cluster_theta=0.3, device=DEVICE),
                  cells, faces)
    assert np.all(ref > 0), "every probe must receive reflected light"
    print("\nmitsuba", theirs[:, 0], "\nreference", ref[:, 0], "\ntree", tree[:, 0])
    return theirs, ref, tree


CORNELL_CELLS = [(5, 5, 5), (12, 8, 8), (2, 13, 12), (7, 3, 2), (3, 12, 10)]
CORNELL_FACES = [(1, (0, 5, 5)), (5, (7, 10, 0)), (2, (3, 3, 11)), (1, (9, 10, 5)), (2, (6, 15, 8))]


@pytest.mark.parametrize("bounces", [1, 2])
def test_cornell_box_against_mitsuba(bounces):
    scene = cornell()
    theirs, ref, tree = compare(scene, CORNELL_CELLS, CORNELL_FACES, bounces)
    assert np.all(theirs > 0)
    err_ref = ref / theirs - 1
    err_tree = tree / theirs - 1
    print(f"cornell bounces={bounces}: reference max |err| {np.abs(err_ref).max():.3f} mean "
          f"{np.abs(err_ref).mean():.3f}; tree mean {np.abs(err_tree).mean():.3f}")
    # the -y face of the short block (probe 7) faces the open front and sees only a strip of
    # floor at grazing angles next to its own base: one radiance per floor face is 26-33% off
    # there (0.0045 against 0.0061, a hundredth of the other probes); the rest agree within 6%
    assert np.abs(err_ref).max() < 0.35
    assert np.abs(np.delete(err_ref, 7, axis=0)).max() < 0.08
    assert np.abs(err_ref).mean() < 0.05
    assert np.abs(err_tree).mean() < 0.10


def test_unlit_room_against_mitsuba():
    scene = two_rooms()
    cells = [(5, 6, 18), (8, 3, 20), (2, 9, 15), (9, 9, 22)]
    faces = [(1, (0, 6, 18)), (4, (6, 6, 23)), (0, (11, 3, 16))]
    result = wm.propagate(scene, method="exact", device=DEVICE)
    for c in cells:
        assert np.all(result.shading[c] == 0)  # really not lit directly
    theirs, ref, tree = compare(scene, cells, faces, 2)
    assert np.all(theirs > 0)
    err_ref = ref / theirs - 1
    err_tree = tree / theirs - 1
    print(f"two rooms: reference max |err| {np.abs(err_ref).max():.3f} mean {np.abs(err_ref).mean():.3f}; "
          f"tree mean {np.abs(err_tree).mean():.3f}")
    assert np.abs(err_ref).max() < 0.12
    assert np.abs(err_ref).mean() < 0.05
    # the face tree traces one visibility segment per cluster: light that reaches this room
    # only through the doorway is mis-seen by whole clusters (measured 19% mean error at
    # theta 0.3), which is why the default gathers every face on its own where it can
    assert np.abs(err_tree).mean() < 0.3


def test_mitsuba_max_depth_one_sees_no_reflection():
    scene = cornell()
    light = scene.lights[0]
    mts = MitsubaProbes(scene.absorption, scene.albedo, light.position, light.intensity,
                        fluence_points=[np.array((5, 5, 5)) + 0.5], max_depth=1, variant="scalar_rgb")
    values, _ = mts.measure(256)
    assert np.all(values == 0)
