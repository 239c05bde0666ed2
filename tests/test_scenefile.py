"""TOML scene files: the bundled scenes load, the format parses as documented, and every
error names the file, the dotted key and the value."""

import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from warp_mas.animation import frame_count, object_offsets, scene_at_frame, scene_background
from warp_mas.objects import Box, Disk, MaskObject, Polygon, Sphere, VoxelObject
from warp_mas.scene import PointLight, Scene
from warp_mas.scenefile import (SceneFileError, SceneFileNotFoundError, SceneFileTypeError, load_scene,
                                loads_scene, parse_scene)

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "scenes").glob("*.toml"))
DOCS = ROOT / "docs" / "scene-files.md"

BASE_2D = """
[grid]
shape = [32, 48]

[materials]
glass = [0.1, 0.1, 0.05]

[[objects]]
shape = "disk"
center = [10, 10]
radius = 3
material = "glass"

[[lights]]
position = [1.5, 1.5]
"""

BASE_3D = """
[grid]
shape = [16, 20, 24]

[materials]
glass = [0.1, 0.1, 0.05]

[[objects]]
shape = "sphere"
center = [8, 10, 12]
radius = 3
material = "glass"

[[lights]]
position = [14.5, 1.5, 1.5]
"""


def write(tmp_path, text, name="scene_under_test.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- the bundled scenes


def bresenham_steps(scene):
    """Cells visited by the paper's method: one ray per boundary cell per light."""
    shape = scene.shape
    idx = np.indices(shape).reshape(len(shape), -1).T
    on_edge = np.any((idx == 0) | (idx == np.array(shape) - 1), axis=1)
    ends = idx[on_edge]
    starts = np.floor(scene.light_positions).astype(int)
    return sum(int((np.abs(ends - s).max(axis=1) + 1).sum()) for s in starts)


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_bundled_scene_loads(path):
    scene = load_scene(path)
    assert isinstance(scene, Scene)
    assert scene.name == path.stem
    assert scene.objects and scene.lights
    assert max(scene.shape) <= 320
    assert bresenham_steps(scene) <= 2e7
    assert scene.render["method"] in ("bresenham", "exact")
    if scene.ndim == 3:
        assert scene.camera is not None and scene.camera["size"][0] > 0
    assert path.stat().st_size < 200_000


def test_expected_scenes_exist():
    names = {p.stem for p in SCENES}
    expected = {"paper_fig08_rays16", "paper_fig12_opaque", "paper_fig13_semiopaque", "paper_fig14_bulbs",
                "paper_fig16_diagonal17", "paper_fig17_soft50", "paper_fig18a_circle_small",
                "paper_fig18b_circle_medium", "paper_fig18c_circle_large", "paper_fig18d_line100",
                "room3d_bulbs", "soft3d_area", "glass_sculpture128"}
    assert expected <= names


def test_paper_scenes_match_the_figures():
    s = load_scene(ROOT / "scenes/paper_fig08_rays16.toml")
    assert s.shape == (16, 16) and len(s.lights) == 1 and np.floor(s.lights[0].position).tolist() == [0, 0]
    semi = (s.absorption > 0) & (s.absorption < 1)
    assert semi.any() and not (s.absorption == 1).any()

    s = load_scene(ROOT / "scenes/paper_fig16_diagonal17.toml")
    p = s.light_positions
    step = np.diff(p, axis=0)  # evenly spaced on a 45-degree diagonal (either one)
    assert len(p) == 17 and np.allclose(np.abs(step[:, 0]), np.abs(step[:, 1])) and np.allclose(step, step[0])
    assert set(np.unique(s.absorption)) <= {0.0, 1.0}

    assert len(load_scene(ROOT / "scenes/paper_fig17_soft50.toml").lights) == 50
    for name, n in [("a_circle_small", 1), ("b_circle_medium", 5), ("c_circle_large", 13), ("d_line100", 100)]:
        s = load_scene(ROOT / f"scenes/paper_fig18{name}.toml")
        assert len(s.objects) == n
        assert all(0 < min(o.material) < 1 or 0 < max(o.material) < 1 for o in s.objects)
    sizes = [np.ptp(load_scene(ROOT / f"scenes/paper_fig18{x}.toml").light_positions, axis=0).max()
             for x in ("a_circle_small", "b_circle_medium", "c_circle_large")]
    assert sizes[0] < sizes[1] < sizes[2]


def test_fig14_bulbs_are_tinted_glass_around_the_lights():
    s = load_scene(ROOT / "scenes/paper_fig14_bulbs.toml")
    assert len(s.lights) == 3
    tints = []
    for light in sorted(s.lights, key=lambda l: l.position[1]):
        y, x = (int(v) for v in light.position)
        assert np.all(s.absorption[y, x] == 0)  # the light sits in the hollow bulb
        row = s.absorption[y, x:]
        shell = row[np.argmax(row.sum(axis=1) > 0)]
        assert 0 < shell.max() < 1
        tints.append(shell)
    left, _, right = tints
    assert left[1] > 5 * max(left[0], left[2])        # absorbs most green
    assert min(right[0], right[2]) > 5 * right[1]     # absorbs most red and blue


def test_3d_scenes_have_cameras_and_semi_opaque_media():
    for name in ("room3d_bulbs", "soft3d_area", "glass_sculpture128"):
        s = load_scene(ROOT / f"scenes/{name}.toml")
        assert s.ndim == 3 and set(s.camera) == {"position", "look_at", "up", "fov_deg", "size"}
    s = load_scene(ROOT / "scenes/glass_sculpture128.toml")
    assert min(s.shape) >= 128
    assert ((s.absorption > 0) & (s.absorption < 1)).any(axis=-1).sum() > 10_000
    assert len(load_scene(ROOT / "scenes/soft3d_area.toml").lights) == 16


# --------------------------------------------------------------------------- parsing


def docs_examples():
    text = DOCS.read_text()
    return re.findall(r"<!-- complete-example -->\s*```toml\n(.*?)```", text, flags=re.S)


def test_documented_examples_parse():
    examples = docs_examples()
    assert len(examples) >= 1
    for text in examples:
        scene = loads_scene(text, source="docs/scene-files.md")
        assert scene.lights and scene.objects


def test_complete_example_fields():
    scene = loads_scene(docs_examples()[0], source="example.toml")
    assert scene.name == "example_room" and scene.shape == (120, 160)
    assert scene.voxel_size == 0.05 and scene.origin == (0.0, 0.0)
    assert [type(o) for o in scene.objects] == [Box, Disk, Disk, Box, Polygon, Disk]
    assert scene.objects[5].material == (0.9, 0.9, 0.9)
    assert len(scene.lights) == 1 + 8 + 6
    assert scene.lights[0].color == (1.0, 0.95, 0.9) and scene.lights[0].intensity == 2.0
    assert {l.falloff for l in scene.lights[9:]} == {"inverse"}
    assert scene.render == {"method": "bresenham", "combine": "mean", "samples": 1, "frames": 40,
                            "background": (0.0, 0.0, 0.0)}
    assert scene.animation[0]["object"] == 5 and [k["frame"] for k in scene.animation[0]["keyframes"]] == [0, 20, 39]
    assert scene.camera is None
    assert np.allclose(scene.absorption[20, 40], 0) and np.allclose(scene.absorption[20, 35], (0.55, 0.05, 0.55))


def test_defaults_and_name_from_file(tmp_path):
    scene = load_scene(write(tmp_path, BASE_3D + "[camera]\nposition = [30, 40, 12]\n", "my_scene.toml"))
    assert scene.name == "my_scene"
    assert scene.render == {"method": "bresenham", "combine": "mean", "samples": 1, "frames": 1,
                            "background": (0.0, 0.0, 0.0)}
    assert scene.camera == {"position": (30.0, 40.0, 12.0), "look_at": (8.0, 10.0, 12.0), "up": (1.0, 0.0, 0.0),
                            "fov_deg": 45.0, "size": (512, 512)}
    assert isinstance(scene.objects[0], Sphere)
    assert scene.absorption.dtype == np.float32 and scene.absorption.shape == (16, 20, 24, 3)
    assert loads_scene(BASE_2D).name == "scene"


def test_parse_scene_takes_a_dict():
    data = {"grid": {"shape": [8, 8], "background": [0.1, 0.2, 0.3]},
            "objects": [{"shape": "box", "min": [0, 0], "max": [2, 2]}],
            "lights": [{"position": [4.5, 4.5]}],
            "render": {"method": "exact", "combine": "sum", "samples": 4}}
    scene = parse_scene(data, source="in-memory.toml")
    assert scene.name == "in-memory"
    assert np.allclose(scene.absorption[0, 0], 1) and np.allclose(scene.absorption[5, 5], (0.1, 0.2, 0.3))
    assert scene.render["method"] == "exact" and scene.render["combine"] == "sum" and scene.render["samples"] == 4
    assert scene.render["background"] == (0.1, 0.2, 0.3)


def test_light_groups_expand(tmp_path):
    text = BASE_3D + """
[[lights]]
kind = "rect"
center = [12, 10, 12]
u = [0, 4, 0]
v = [0, 0, 4]
counts = [3, 2]
color = [0.5, 0.5, 1]

[[lights]]
kind = "disk"
center = [12, 10, 12]
radius = 3
count = 7
normal = [1, 1, 0]

[[lights]]
kind = "line"
start = [1, 1, 1]
end = [1, 1, 20]
count = 4
intensity = 3

[[lights]]
kind = "sphere"
center = [8, 10, 12]
radius = 2
count = 5
"""
    scene = load_scene(write(tmp_path, text))
    assert len(scene.lights) == 1 + 6 + 7 + 4 + 5
    assert all(isinstance(l, PointLight) for l in scene.lights)
    assert {l.color for l in scene.lights[1:7]} == {(0.5, 0.5, 1.0)}
    assert {l.intensity for l in scene.lights[14:18]} == {3.0}


def test_mask_and_voxel_paths_are_relative_to_the_scene_file(tmp_path, monkeypatch):
    folder = tmp_path / "scenes"
    folder.mkdir()
    pixels = np.full((6, 6), 255, np.uint8)
    pixels[1:4, 2:5] = 0
    Image.fromarray(pixels).save(folder / "shape.png")
    text = BASE_2D + """
[[objects]]
shape = "mask"
path = "shape.png"
origin = [20, 30]
material = [0.5, 0.5, 0.5]
"""
    monkeypatch.chdir(tmp_path)  # not the scene's folder
    scene = load_scene(write(folder, text))
    assert isinstance(scene.objects[1], MaskObject)
    assert np.allclose(scene.absorption[21:24, 32:35], 0.5) and (scene.absorption[..., 0] == 0.5).sum() == 9

    np.save(folder / "vox.npy", np.ones((2, 3, 4), bool))
    scene = load_scene(write(folder, BASE_3D + '[[objects]]\nshape = "voxels"\npath = "vox.npy"\norigin = [1, 1, 1]\n'))
    assert isinstance(scene.objects[1], VoxelObject) and (scene.absorption[..., 0] == 1).sum() == 24


# --------------------------------------------------------------------------- errors

ERRORS = [
    # (id, base, old, new, key, value, exception): replace old by new; old None: append new; "^": prepend
    ("unknown top-level key", BASE_2D, "^", "colour = 3\n", "colour", 3, ValueError),
    ("unknown grid key", BASE_2D, "[grid]", "[grid]\nsize = 4", "grid.size", 4, ValueError),
    ("unknown object key", BASE_2D, "radius = 3", "raduis = 3", "objects[0].raduis", 3, ValueError),
    ("unknown light key", BASE_2D, "position = [1.5, 1.5]", "position = [1.5, 1.5]\nbrightness = 2",
     "lights[0].brightness", 2, ValueError),
    ("unknown render key", BASE_2D, None, "[render]\nshadows = true\n", "render.shadows", True, ValueError),
    ("unknown camera key", BASE_3D, None, "[camera]\nposition = [1, 2, 3]\nzoom = 2\n", "camera.zoom", 2, ValueError),
    ("unknown keyframe key", BASE_2D, None,
     "[[animation]]\nobject = 0\nkeyframes = [{frame = 0, offset = [0, 0], ease = 'in'}]\n",
     "animation[0].keyframes[0].ease", "in", ValueError),
    ("unknown material", BASE_2D, 'material = "glass"', 'material = "glas"', "objects[0].material", "glas", ValueError),
    ("unknown background", BASE_2D, "[grid]", '[grid]\nbackground = "fog"', "grid.background", "fog", ValueError),
    ("unknown shape", BASE_2D, 'shape = "disk"', 'shape = "star"', "objects[0].shape", "star", ValueError),
    ("3D shape in 2D", BASE_2D, 'shape = "disk"', 'shape = "sphere"', "objects[0].shape", "sphere", ValueError),
    ("2D shape in 3D", BASE_3D, 'shape = "sphere"', 'shape = "disk"', "objects[0].shape", "disk", ValueError),
    ("unknown light kind", BASE_2D, "position = [1.5, 1.5]", 'kind = "spot"\nposition = [1.5, 1.5]',
     "lights[0].kind", "spot", ValueError),
    ("circle in 3D", BASE_3D, None, '[[lights]]\nkind = "circle"\ncenter = [8, 8, 8]\nradius = 2\ncount = 3\n',
     "lights[1].kind", "circle", ValueError),
    ("camera in 2D", BASE_2D, None, "[camera]\nposition = [1, 2, 3]\n", "camera", {"position": [1, 2, 3]}, ValueError),
    ("radius wrong type", BASE_2D, "radius = 3", 'radius = "3"', "objects[0].radius", "3", TypeError),
    ("shape wrong type", BASE_2D, "shape = [32, 48]", 'shape = "32x48"', "grid.shape", "32x48", TypeError),
    ("count wrong type", BASE_2D, None, '[[lights]]\nkind = "line"\nstart = [1, 1]\nend = [1, 9]\ncount = 2.5\n',
     "lights[1].count", 2.5, TypeError),
    ("position wrong type", BASE_2D, "position = [1.5, 1.5]", "position = 1.5", "lights[0].position", 1.5, TypeError),
    ("material wrong type", BASE_2D, 'material = "glass"', "material = 7", "objects[0].material", 7, TypeError),
    ("filled wrong type", BASE_2D, None,
     '[[lights]]\nkind = "circle"\ncenter = [8, 8]\nradius = 2\ncount = 3\nfilled = "yes"\n',
     "lights[1].filled", "yes", TypeError),
    ("objects not an array", BASE_2D.replace("[[objects]]", "[objects]"), None, "", "objects", None, TypeError),
    ("negative radius", BASE_2D, "radius = 3", "radius = -3", "objects[0].radius", -3, ValueError),
    ("absorption above 1", BASE_2D, "glass = [0.1, 0.1, 0.05]", "glass = [0.1, 1.5, 0.05]", "materials.glass",
     [0.1, 1.5, 0.05], ValueError),
    ("material of 2 channels", BASE_2D, "glass = [0.1, 0.1, 0.05]", "glass = [0.1, 0.1]", "materials.glass",
     [0.1, 0.1], ValueError),
    ("builtin redefined", BASE_2D, "[materials]", "[materials]\nempty = [0.1, 0, 0]", "materials.empty",
     [0.1, 0, 0], ValueError),
    ("zero grid size", BASE_2D, "shape = [32, 48]", "shape = [32, 0]", "grid.shape", [32, 0], ValueError),
    ("huge grid", BASE_2D, "shape = [32, 48]", "shape = [100000, 100000]", "grid.shape", [100000, 100000], ValueError),
    ("grid of 4 axes", BASE_2D, "shape = [32, 48]", "shape = [2, 2, 2, 2]", "grid.shape", [2, 2, 2, 2], ValueError),
    ("zero voxel size", BASE_2D, "[grid]", "[grid]\nvoxel_size = 0", "grid.voxel_size", 0, ValueError),
    ("samples zero", BASE_2D, None, "[render]\nsamples = 0\n", "render.samples", 0, ValueError),
    ("unknown method", BASE_2D, None, '[render]\nmethod = "phong"\n', "render.method", "phong", ValueError),
    ("unknown combine", BASE_2D, None, '[render]\ncombine = "max"\n', "render.combine", "max", ValueError),
    ("fov too wide", BASE_3D, None, "[camera]\nposition = [1, 2, 3]\nfov_deg = 200\n", "camera.fov_deg", 200, ValueError),
    ("camera size", BASE_3D, None, "[camera]\nposition = [1, 2, 3]\nsize = [0, 10]\n", "camera.size", [0, 10], ValueError),
    ("camera looks at itself", BASE_3D, None, "[camera]\nposition = [1, 2, 3]\nlook_at = [1, 2, 3]\n",
     "camera.look_at", [1.0, 2.0, 3.0], ValueError),
    ("camera up parallel", BASE_3D, None, "[camera]\nposition = [30, 10, 12]\nlook_at = [0, 10, 12]\n",
     "camera.up", [1.0, 0.0, 0.0], ValueError),
    ("negative intensity", BASE_2D, "position = [1.5, 1.5]", "position = [1.5, 1.5]\nintensity = -1",
     "lights[0].intensity", -1, ValueError),
    ("negative color", BASE_2D, "position = [1.5, 1.5]", "position = [1.5, 1.5]\ncolor = [1, -1, 1]",
     "lights[0].color", [1, -1, 1], ValueError),
    ("unknown falloff", BASE_2D, "position = [1.5, 1.5]", 'position = [1.5, 1.5]\nfalloff = "cubic"',
     "lights[0].falloff", "cubic", ValueError),
    ("box max below min", BASE_2D, None, '[[objects]]\nshape = "box"\nmin = [5, 5]\nmax = [5, 9]\n',
     "objects[1].max", [5, 9], ValueError),
    ("polygon of two points", BASE_2D, None, '[[objects]]\nshape = "polygon"\npoints = [[0, 0], [1, 1]]\n',
     "objects[1].points", [[0, 0], [1, 1]], ValueError),
    ("polygon point of 3", BASE_2D, None, '[[objects]]\nshape = "polygon"\npoints = [[0, 0], [1, 1], [1, 2, 3]]\n',
     "objects[1].points[2]", [1, 2, 3], ValueError),
    ("cylinder without axis", BASE_3D, None,
     '[[objects]]\nshape = "cylinder"\nstart = [1, 1, 1]\nend = [1, 1, 1]\nradius = 1\n', "objects[1].end", [1, 1, 1],
     ValueError),
    ("light outside grid", BASE_2D, "position = [1.5, 1.5]", "position = [1.5, 48]", "lights[0].position",
     [1.5, 48], ValueError),
    ("light at negative position", BASE_2D, "position = [1.5, 1.5]", "position = [-0.5, 3]", "lights[0].position",
     [-0.5, 3], ValueError),
    ("line leaves grid", BASE_2D, None, '[[lights]]\nkind = "line"\nstart = [1, 1]\nend = [1, 60]\ncount = 5\n',
     "lights[1].end", [1, 60], ValueError),
    ("circle leaves grid", BASE_2D, None, '[[lights]]\nkind = "circle"\ncenter = [16, 24]\nradius = 20\ncount = 8\n',
     "lights[1].radius", 20, ValueError),
    ("circle centre outside", BASE_2D, None, '[[lights]]\nkind = "circle"\ncenter = [50, 24]\nradius = 2\ncount = 8\n',
     "lights[1].center", [50, 24], ValueError),
    ("disk leaves grid", BASE_3D, None, '[[lights]]\nkind = "disk"\ncenter = [8, 10, 12]\nradius = 30\ncount = 8\n',
     "lights[1].radius", 30, ValueError),
    ("rect leaves grid", BASE_3D, None,
     '[[lights]]\nkind = "rect"\ncenter = [8, 10, 12]\nu = [0, 3, 0]\nv = [0, 0, 40]\ncounts = [2, 2]\n',
     "lights[1].v", [0, 0, 40], ValueError),
    ("rect parallel edges", BASE_3D, None,
     '[[lights]]\nkind = "rect"\ncenter = [8, 10, 12]\nu = [0, 3, 0]\nv = [0, 1, 0]\ncounts = [2, 2]\n',
     "lights[1].v", [0, 1, 0], ValueError),
    ("no lights", BASE_2D.split("[[lights]]")[0], None, "", "lights", None, ValueError),
    ("missing radius", BASE_2D, "radius = 3\n", "", "objects[0].radius", None, ValueError),
    ("missing grid", BASE_2D.replace("[grid]\nshape = [32, 48]", ""), None, "", "grid", None, ValueError),
    ("missing mask file", BASE_2D, None, '[[objects]]\nshape = "mask"\npath = "nowhere/shape.png"\n',
     "objects[1].path", "nowhere/shape.png", FileNotFoundError),
    ("missing voxel file", BASE_3D, None, '[[objects]]\nshape = "voxels"\npath = "vox.npy"\n',
     "objects[1].path", "vox.npy", FileNotFoundError),
    ("animated object index", BASE_2D, None, "[[animation]]\nobject = 4\nkeyframes = [{frame = 0, offset = [0, 0]}]\n",
     "animation[0].object", 4, ValueError),
    ("duplicate keyframe", BASE_2D, None,
     "[[animation]]\nobject = 0\nkeyframes = [{frame = 3, offset = [0, 0]}, {frame = 3, offset = [1, 0]}]\n",
     "animation[0].keyframes[1].frame", 3, ValueError),
    ("keyframe past last frame", BASE_2D, None,
     "[render]\nframes = 5\n[[animation]]\nobject = 0\nkeyframes = [{frame = 9, offset = [0, 0]}]\n",
     "animation[0].keyframes[0].frame", 9, ValueError),
    ("offset of 3 in 2D", BASE_2D, None, "[[animation]]\nobject = 0\nkeyframes = [{frame = 0, offset = [0, 0, 1]}]\n",
     "animation[0].keyframes[0].offset", [0, 0, 1], ValueError),
    ("negative frame", BASE_2D, None, "[[animation]]\nobject = 0\nkeyframes = [{frame = -1, offset = [0, 0]}]\n",
     "animation[0].keyframes[0].frame", -1, ValueError),
    ("name not a string", BASE_2D, "^", "name = 5\n", "name", 5, TypeError),
    # hostile values (issue 10): each was an OverflowError, a NaN-to-int ValueError, or a late failure
    ("disk radius 1e300", BASE_2D, "radius = 3", "radius = 1e300", "objects[0].radius", 1e300, ValueError),
    ("disk centre 1e300", BASE_2D, "center = [10, 10]", "center = [1e300, 10]", "objects[0].center", [1e300, 10],
     ValueError),
    ("sphere radius 1e300", BASE_3D, None, '[[objects]]\nshape = "sphere"\ncenter = [4, 4, 4]\nradius = 1e300\n',
     "objects[1].radius", 1e300, ValueError),
    ("cylinder at +-1e300", BASE_3D, None,
     '[[objects]]\nshape = "cylinder"\nstart = [-1e300, 4, 4]\nend = [1e300, 4, 4]\nradius = 2\n',
     "objects[1].start", [-1e300, 4, 4], ValueError),
    ("box at 1e300", BASE_3D, None, '[[objects]]\nshape = "box"\nmin = [0, 0, 0]\nmax = [1e300, 4, 4]\n',
     "objects[1].max", [1e300, 4, 4], ValueError),
    ("polygon at 1e300", BASE_2D, None, '[[objects]]\nshape = "polygon"\npoints = [[0, 0], [1e300, 1], [1, 5]]\n',
     "objects[1].points[1]", [1e300, 1], ValueError),
    ("offset 1e300", BASE_2D, None, "[[animation]]\nobject = 0\nkeyframes = [{frame = 0, offset = [1e300, 0]}]\n",
     "animation[0].keyframes[0].offset", [1e300, 0], ValueError),
    ("camera at 1e300", BASE_3D, None, "[camera]\nposition = [1e300, 2, 3]\n", "camera.position", [1e300, 2, 3],
     ValueError),
    ("rect edge 1e300", BASE_3D, None,
     '[[lights]]\nkind = "rect"\ncenter = [8, 10, 12]\nu = [0, 1e300, 0]\nv = [0, 0, 1e300]\ncounts = [2, 2]\n',
     "lights[1].u", [0, 1e300, 0], ValueError),
    ("samples with the default method", BASE_2D, None, "[render]\nsamples = 4\n", "render.samples", 4, ValueError),
]


@pytest.mark.parametrize("case", ERRORS, ids=[c[0] for c in ERRORS])
def test_errors_name_file_key_and_value(tmp_path, case):
    _, base, old, new, key, value, exc = case
    if old == "^":
        text = new + base
    elif old is None:
        text = base + "\n" + new
    else:
        assert old in base
        text = base.replace(old, new, 1)
    path = write(tmp_path, text, "bad_scene.toml")
    with pytest.raises(exc) as info:
        load_scene(path)
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, SceneFileError)
    message = str(err)
    assert str(path) in message
    assert key in message
    if value is not None:
        assert repr(value) in message
    assert err.key == key


def test_wrong_types_are_type_errors_and_value_errors():
    with pytest.raises(SceneFileTypeError) as info:
        loads_scene(BASE_2D.replace("radius = 3", "radius = [3]"), source="t.toml")
    assert isinstance(info.value, TypeError) and isinstance(info.value, ValueError)


def test_toml_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path, "[grid]\nshape = [4, 4]\nvoxel_size = = 2\n", "broken.toml")
    with pytest.raises(ValueError, match=r"broken\.toml.*line 3"):
        load_scene(path)


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneFileNotFoundError, match="no_such_scene.toml"):
        load_scene(tmp_path / "no_such_scene.toml")
    with pytest.raises(ValueError):
        load_scene(tmp_path / "no_such_scene.toml")


def test_unreadable_mask_names_key(tmp_path):
    (tmp_path / "bad.npy").write_bytes(b"garbage")
    text = BASE_2D + '[[objects]]\nshape = "mask"\npath = "bad.npy"\n'
    with pytest.raises(ValueError, match=r"scene_under_test\.toml: objects\[1\]\.path = 'bad\.npy'"):
        load_scene(write(tmp_path, text))


# --------------------------------------------------------------------------- animation


ANIMATED = BASE_2D + """
[[objects]]
shape = "box"
min = [20, 0]
max = [24, 4]

[render]
frames = 30

[[animation]]
object = 1
keyframes = [{ frame = 20, offset = [0, 40] }, { frame = 10, offset = [0, 20] }]
"""


def test_animation_offsets_interpolate_and_hold():
    scene = loads_scene(ANIMATED, source="anim.toml")
    assert frame_count(scene) == 30
    assert [k["frame"] for k in scene.animation[0]["keyframes"]] == [10, 20]  # sorted
    assert object_offsets(scene, 0) == [(0.0, 0.0), (0.0, 20.0)]    # held before the first keyframe
    assert object_offsets(scene, 15) == [(0.0, 0.0), (0.0, 30.0)]   # linear in between
    assert object_offsets(scene, 29) == [(0.0, 0.0), (0.0, 40.0)]   # held after the last
    with pytest.raises(ValueError):
        object_offsets(scene, 30)


def test_scene_at_frame_moves_objects_and_keeps_the_base():
    scene = loads_scene(ANIMATED, source="anim.toml")
    base = scene.absorption.copy()
    frame = scene_at_frame(scene, 15)
    assert np.array_equal(scene.absorption, base) and scene.objects[1].min == (20.0, 0.0)
    assert frame.objects[1].min == (20.0, 30.0)
    assert np.all(frame.absorption[20:24, 30:34] == 1) and np.all(frame.absorption[20:24, 0:4] == 0)
    assert np.array_equal(frame.absorption[..., 0] == 1, frame.objects[1].mask(scene.shape))
    late = scene_at_frame(scene, 29)  # the box at x = 40..44 is clipped to 40..48
    assert (late.absorption[..., 0] == 1).sum() == 4 * 4
    assert scene_background(scene) == (0.0, 0.0, 0.0)


def test_frame_count_without_render_frames():
    scene = loads_scene(ANIMATED.replace("[render]\nframes = 30\n", ""), source="anim.toml")
    assert frame_count(scene) == 21 and scene.render["frames"] == 21
    assert frame_count(loads_scene(BASE_2D)) == 1


def _bomb_png(path, side=20000):
    """A valid ~100-byte PNG whose header claims ``side`` x ``side`` pixels."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\0" * 100))
                     + chunk(b"IEND", b""))


def _huge_npy(path, shape=(32768, 32768, 32768)):
    """A .npy header that claims a huge float32 array, with no data after it."""
    import struct

    header = f"{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}"
    header += " " * (118 - len(header)) + "\n"
    path.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode())


HOSTILE_FILES = [
    ("decompression-bomb PNG", "mask", "bomb.png", _bomb_png, ("400000000 pixels",)),
    ("huge .npy header", "voxels", "huge.npy", _huge_npy, ("32768", "truncated")),
    ("an image above the cell limit", "mask", "wide.png",
     lambda p: Image.fromarray(np.zeros((40, 30), np.uint8)).save(p), ("(40, 30)", "limit of 1000 cells")),
    ("a .npy above the cell limit", "voxels", "big.npy",
     lambda p: np.save(p, np.zeros((10, 11, 12), bool)), ("(10, 11, 12)", "limit of 1000 cells")),
]


@pytest.mark.parametrize("case", HOSTILE_FILES, ids=[c[0] for c in HOSTILE_FILES])
def test_hostile_data_files_are_one_scene_file_error(tmp_path, case, monkeypatch):
    import warnings

    import warp_mas.objects as objects

    monkeypatch.setattr(objects, "MAX_MASK_CELLS", 1000)  # the limit is checked from the header
    _, shape, name, make, words = case
    make(tmp_path / name)
    base = BASE_2D if shape == "mask" else BASE_3D
    scene = write(tmp_path, base + f'\n[[objects]]\nshape = "{shape}"\npath = "{name}"\n', "hostile.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SceneFileError) as info:
            load_scene(scene)
    message = str(info.value)
    assert "\n" not in message and str(scene) in message and "objects[1].path" in message and name in message
    for word in words:
        assert word in message


def test_deep_toml_nesting_is_a_scene_file_error(tmp_path):
    scene = write(tmp_path, "a = " + "[" * 500 + "]" * 500 + "\n", "deep.toml")
    with pytest.raises(SceneFileError, match="deep.toml.*nested too deeply"):
        load_scene(scene)


def test_over_long_mask_path_is_a_scene_file_error(tmp_path):
    scene = write(tmp_path, BASE_2D + '\n[[objects]]\nshape = "mask"\npath = "' + "a" * 300 + '.png"\n', "long.toml")
    with pytest.raises(SceneFileError, match="objects\\[1\\]\\.path.*cannot look up"):
        load_scene(scene)


def test_hostile_values_raise_no_warnings():
    import warnings

    text = BASE_3D + '\n[[objects]]\nshape = "cylinder"\nstart = [-1e300, 4, 4]\nend = [1e300, 4, 4]\nradius = 2\n'
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SceneFileError):
            loads_scene(text)


def test_samples_with_method_exact_still_load():
    scene = loads_scene(BASE_2D + '\n[render]\nmethod = "exact"\nsamples = 4\n')
    assert scene.render["samples"] == 4


@pytest.mark.parametrize("tables, key, value", [
    ('[[lights]]\nkind = "line"\nstart = [1.5, 1.5]\nend = [1.5, 40.5]\ncount = 30\n' * 2, "lights[2].count", 30),
    ('[[lights]]\nkind = "line"\nstart = [1.5, 1.5]\nend = [1.5, 40.5]\ncount = 49\n'
     '[[lights]]\nposition = [3.5, 3.5]\n', "lights[2].position", [3.5, 3.5]),
    ('[[lights]]\nkind = "circle"\ncenter = [16, 16]\nradius = 4\ncount = 50\nfilled = true\n',
     "lights[1].count", 50),
])
def test_the_light_limit_counts_every_group_together(tables, key, value, monkeypatch):
    import warp_mas.scenefile as scenefile

    monkeypatch.setattr(scenefile, "MAX_LIGHTS", 50)  # 65536 in files; small here to stay fast
    with pytest.raises(SceneFileError) as info:
        loads_scene(BASE_2D + "\n" + tables, source="many.toml")
    assert info.value.key == key and repr(value) in str(info.value) and "all [[lights]] tables together" in str(info.value)
    exactly = '[[lights]]\nkind = "line"\nstart = [1.5, 1.5]\nend = [1.5, 40.5]\ncount = 49\n'
    assert len(loads_scene(BASE_2D + "\n" + exactly, source="ok.toml").lights) == 50  # the limit itself is fine


def test_a_grid_too_large_for_the_memory_is_a_scene_file_error(monkeypatch):
    import warp_mas.memory as memory

    monkeypatch.setattr(memory, "_host_available", lambda: 2**50)
    monkeypatch.setenv("WARP_MAS_MEMORY_LIMIT", "1M")
    with pytest.raises(SceneFileError) as info:
        loads_scene("[grid]\nshape = [512, 512, 512]\n[[lights]]\nposition = [1.5, 1.5, 1.5]\n", source="big.toml")
    assert info.value.key == "grid.shape" and "needs about 3.4 GiB" in str(info.value)
