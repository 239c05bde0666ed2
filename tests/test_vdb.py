"""OpenVDB files, read back by OpenVDB's own reader (and by Blender where it is installed).

The reader is ``pyopenvdb`` from Debian's ``python3-openvdb`` (OpenVDB 10), which exists only
for the system Python ``/usr/bin/python3``: it runs in a subprocess. If it is missing, the
fixture installs it with ``apt-get`` and skips only when that is impossible (no apt-get, no
root, no network).
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.io.vdb_format import Grid, write_vdb_grids

from devices import DEVICE

SYSTEM_PYTHON = "/usr/bin/python3"

READER = r"""
import json, sys
import numpy as np
import pyopenvdb as vdb

path, out = sys.argv[1], sys.argv[2]
report = {"file": {k: str(v) for k, v in vdb.readMetadata(path).items()}, "grids": {}}
for meta in vdb.readAllGridMetadata(path):
    grid = vdb.read(path, meta.name)
    lo, hi = grid.evalActiveVoxelBoundingBox()
    shape = tuple(int(h) + 1 for h in hi) if grid.activeVoxelCount() else (1, 1, 1)
    dims = [int(v) for v in sys.argv[3].split(",")] if len(sys.argv) > 3 else list(shape)
    array = np.zeros(tuple(dims) + ((3,) if grid.valueTypeName == "vec3s" else ()), np.float32)
    grid.copyToArray(array, ijk=(0, 0, 0))
    np.save(f"{out}/{meta.name}.npy", array)
    report["grids"][meta.name] = {
        "type": type(grid).__name__, "value_type": grid.valueTypeName, "class": grid.gridClass,
        "active": int(grid.activeVoxelCount()), "bbox": [list(lo), list(hi)],
        "voxel_size": list(grid.transform.voxelSize()),
        "world_of_origin": list(grid.transform.indexToWorld((0, 0, 0))),
        "world_of_111": list(grid.transform.indexToWorld((1, 1, 1))),
        "leaves": int(grid.leafCount()), "metadata": {k: str(v) for k, v in grid.metadata.items()},
    }
print(json.dumps(report))
"""


def _has_pyopenvdb() -> bool:
    if not os.path.exists(SYSTEM_PYTHON):
        return False
    return subprocess.run([SYSTEM_PYTHON, "-c", "import pyopenvdb"], capture_output=True).returncode == 0


@pytest.fixture(scope="session")
def openvdb_reader():
    """Path of a Python that imports pyopenvdb, installing Debian's package if needed."""
    if not _has_pyopenvdb():
        apt = shutil.which("apt-get")
        if apt is None or os.geteuid() != 0:
            pytest.skip("pyopenvdb is not installed and apt-get cannot install it here (no apt-get or not root)")
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        subprocess.run([apt, "update", "-q"], capture_output=True, env=env, timeout=600)
        subprocess.run([apt, "install", "-y", "-q", "python3-openvdb"], capture_output=True, env=env, timeout=900)
        if not _has_pyopenvdb():
            pytest.skip("pyopenvdb could not be installed (apt-get install python3-openvdb failed)")
    return SYSTEM_PYTHON


def read_back(reader, path: Path, tmp_path: Path, dims=None):
    out = tmp_path / f"read_{path.stem}"
    out.mkdir()
    args = [reader, "-c", READER, str(path), str(out)] + ([",".join(map(str, dims))] if dims else [])
    done = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    arrays = {name: np.load(out / f"{name}.npy") for name in report["grids"]}
    return report, arrays


def xyz(array):
    """Array order (z, y, x[, c]) to OpenVDB index order (i, j, k) = (x, y, z)."""
    return np.asarray(array).transpose((2, 1, 0) + tuple(range(3, np.ndim(array))))


@pytest.fixture(scope="module")
def room():
    grid = np.zeros((12, 20, 30, 3), np.float32)
    grid[:2] = 1.0                                  # floor
    grid[5:9, 6:12, 10:20] = (0.2, 0.5, 0.05)       # tinted glass block
    grid[4:6, 14:16, 22:26] = 1.0                   # an opaque box
    lights = [wm.PointLight((10.5, 10.0, 8.0), color=(1, 0.8, 0.6)), wm.PointLight((10.5, 4.0, 25.0))]
    scene = wm.Scene(grid, lights, voxel_size=0.25, origin=(1.0, -2.0, 3.0), name="room")
    return scene, wm.propagate(scene, method="exact", device=DEVICE)


@pytest.mark.parametrize("compression", ["zip", "none"])
def test_openvdb_reads_every_grid(openvdb_reader, room, tmp_path, compression):
    scene, result = room
    path = wm.write_vdb(tmp_path / "room.vdb", result, absorption=scene.absorption, per_light=True,
                        compression=compression)
    report, arrays = read_back(openvdb_reader, path, tmp_path, dims=(30, 20, 12))
    grids = report["grids"]
    assert set(grids) == {"shading", "density", "shading_light0", "shading_light1"}
    assert grids["shading"]["type"] == "Vec3SGrid" and grids["density"]["type"] == "FloatGrid"
    assert grids["density"]["class"] == "fog volume"
    assert grids["shading"]["metadata"]["vector_type"] == "invariant"
    # values, in (i, j, k) = (x, y, z) order, bit for bit
    np.testing.assert_array_equal(arrays["shading"], xyz(result.shading))
    for k in range(2):
        np.testing.assert_array_equal(arrays[f"shading_light{k}"], xyz(result.per_light[k]))
    # density: mean RGB extinction -ln(1 - a) per world unit; opaque cells 20 per cell length
    a = scene.absorption.astype(np.float64)
    sigma = np.where(a >= 1, 20.0, -np.log(1.0 - np.minimum(a, 0.999999)))
    expected = sigma.mean(axis=-1) / 0.25
    np.testing.assert_allclose(arrays["density"], xyz(expected), rtol=1e-6)
    # inactive voxels are the empty cells: only absorbing cells are active in the fog volume
    assert grids["density"]["active"] == int(np.count_nonzero(a.max(axis=-1)))
    assert grids["shading"]["active"] == int(np.count_nonzero(result.shading.max(axis=-1)))
    # the bounds OpenVDB's tools show without loading the voxels, in (i, j, k)
    ijk = np.argwhere(xyz(a.max(axis=-1)) > 0)
    assert grids["density"]["metadata"]["file_bbox_min"] == str(tuple(int(v) for v in ijk.min(axis=0)))
    assert grids["density"]["metadata"]["file_bbox_max"] == str(tuple(int(v) for v in ijk.max(axis=0)))
    assert grids["density"]["metadata"]["file_voxel_count"] == str(len(ijk))
    assert grids["density"]["bbox"] == [list(ijk.min(axis=0)), list(ijk.max(axis=0))]
    # transform: voxel centres at the cell centres, world = origin + (index + 0.5) * voxel size
    for grid in grids.values():
        assert grid["voxel_size"] == [0.25, 0.25, 0.25]
        assert grid["world_of_origin"] == pytest.approx([3.0 + 0.125, -2.0 + 0.125, 1.0 + 0.125])
        assert grid["world_of_111"] == pytest.approx([3.375, -1.625, 1.375])
    assert report["file"]["creator"].startswith("warp-mas")


def test_zip_is_smaller_and_reads_the_same(openvdb_reader, room, tmp_path):
    scene, result = room
    small = wm.write_vdb(tmp_path / "zip.vdb", result, absorption=scene.absorption)
    large = wm.write_vdb(tmp_path / "raw.vdb", result, absorption=scene.absorption, compression="none")
    assert small.stat().st_size < large.stat().st_size
    _, a = read_back(openvdb_reader, small, tmp_path, dims=(30, 20, 12))
    _, b = read_back(openvdb_reader, large, tmp_path, dims=(30, 20, 12))
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])


@pytest.mark.parametrize("shape", [(3, 5, 140), (130, 2, 9), (8, 8, 8), (1, 1, 1), (17, 129, 3)])
def test_tree_across_node_boundaries(openvdb_reader, tmp_path, shape, rng):
    """Leaves (8), lower internal nodes (128) and partly filled leaves at the grid's edges, with
    zeros (inactive voxels) scattered through them."""
    vec = rng.random(shape + (3,)).astype(np.float32)
    vec[rng.random(shape) < 0.3] = 0.0
    vec[: shape[0] // 2, : shape[1] // 2] = 0.0         # whole empty leaves
    scalar = (rng.random(shape).astype(np.float32) - 0.5) * 1e3
    path = tmp_path / "t.vdb"
    with open(path, "wb") as handle:
        write_vdb_grids(handle, [Grid("v", vec, vector_type="invariant"), Grid("s", scalar)], 2.0, (0, 0, 0), "zip")
    report, arrays = read_back(openvdb_reader, path, tmp_path, dims=shape)
    np.testing.assert_array_equal(arrays["v"], vec)
    np.testing.assert_array_equal(arrays["s"], scalar)
    assert report["grids"]["v"]["active"] == int(np.any(vec != 0, axis=-1).sum())
    assert report["grids"]["s"]["active"] == int(np.count_nonzero(scalar))


def test_2d_result_is_a_slab(openvdb_reader, tmp_path):
    grid = np.zeros((10, 14, 3), np.float32)
    grid[4:6, 3:9] = 1.0
    result = wm.propagate(wm.Scene(grid, [wm.PointLight((1.5, 7.0))]), device=DEVICE)
    report, arrays = read_back(openvdb_reader, wm.write_vdb(tmp_path / "flat.vdb", result), tmp_path, dims=(14, 10, 1))
    np.testing.assert_array_equal(arrays["shading"][:, :, 0], result.shading.transpose(1, 0, 2))
    assert report["grids"]["shading"]["bbox"][1][2] == 0


def test_bad_arguments_write_nothing(room, tmp_path):
    scene, result = room
    cases = [
        (dict(path=tmp_path / "a.nvdb"), ValueError, "must end in .vdb"),
        (dict(compression="blosc"), ValueError, "compression must be one of"),
        (dict(absorption=scene.absorption[:, :, :-1]), ValueError, "absorption must have the result's shape"),
        (dict(absorption=scene.absorption * 2), ValueError, "absorption must be finite and in [0, 1]"),
        (dict(grids={"shading": result.shading}), ValueError, "used twice"),
        (dict(grids={"x": result.shading[..., :2]}), ValueError, "grids['x'] must have shape"),
        (dict(grids={"bad": np.full(result.shape, np.nan)}), ValueError, "must be finite"),
        (dict(per_light="yes"), TypeError, "per_light must be True or False"),
    ]
    for kwargs, error, message in cases:
        path = kwargs.pop("path", tmp_path / "bad.vdb")
        with pytest.raises(error, match=message.replace("[", r"\[").replace("]", r"\]")):
            wm.write_vdb(path, result, **kwargs)
        assert not path.exists()
    combined = wm.propagate(scene, device=DEVICE, per_light=False)
    with pytest.raises(ValueError, match="per_light=True needs"):
        wm.write_vdb(tmp_path / "bad.vdb", combined, per_light=True)
    assert sorted(os.listdir(tmp_path)) == []


def test_extra_grids_by_name(openvdb_reader, room, tmp_path):
    """The way further fields (an indirect-light grid, say) join the file."""
    scene, result = room
    indirect = (0.5 * result.shading).astype(np.float32)
    mask = (scene.absorption.max(axis=-1) == 1).astype(np.float32)
    path = wm.write_vdb(tmp_path / "more.vdb", result, grids={"indirect": indirect, "walls": mask})
    report, arrays = read_back(openvdb_reader, path, tmp_path, dims=(30, 20, 12))
    assert report["grids"]["indirect"]["type"] == "Vec3SGrid" and report["grids"]["walls"]["type"] == "FloatGrid"
    np.testing.assert_array_equal(arrays["indirect"], xyz(indirect))
    np.testing.assert_array_equal(arrays["walls"], xyz(mask))


ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.skipif(shutil.which("blender") is None, reason="Blender is not installed (optional: apt-get install blender)")
def test_blender_loads_the_file_with_the_documented_script(room, tmp_path):
    """docs/blender/load_vdb.py, headless: Blender opens the grids and takes the material."""
    scene, result = room
    path = wm.write_vdb(tmp_path / "room.vdb", result, absorption=scene.absorption, per_light=True)
    check = ("import bpy, json; o = bpy.context.active_object; print('GRIDS', json.dumps({"
             "'grids': sorted([g.name, g.data_type] for g in o.data.grids), 'material': o.active_material.name, "
             "'lo': list(o.bound_box[0]), 'hi': list(o.bound_box[6])}))")
    done = subprocess.run(["blender", "-b", "--factory-startup", "--python", str(ROOT / "docs" / "blender" / "load_vdb.py"),
                           "--python-expr", check, "--", str(path)], capture_output=True, text=True, timeout=300)
    line = next((l for l in done.stdout.splitlines() if l.startswith("GRIDS")), None)
    assert line is not None, done.stdout[-2000:] + done.stderr[-2000:]
    report = json.loads(line[len("GRIDS "):])
    assert report["grids"] == [["density", "FLOAT"], ["shading", "VECTOR_FLOAT"], ["shading_light0", "VECTOR_FLOAT"],
                               ["shading_light1", "VECTOR_FLOAT"]]
    assert report["material"] == "warp-mas"
    # Blender's bounds are the centres of the first and last voxels of whole 8^3 leaves, in world
    # units (x, y, z) = origin (3, -2, 1) + (index + 0.5) * 0.25: 30 x 20 x 12 voxels fill 4 x 3 x 2
    # leaves, so the last indices are (31, 23, 15), with +z up
    assert report["lo"] == pytest.approx([3.125, -1.875, 1.125])
    assert report["hi"] == pytest.approx([3.0 + 31.5 * 0.25, -2.0 + 23.5 * 0.25, 1.0 + 15.5 * 0.25])
