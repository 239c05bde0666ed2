"""Hostile input, generated: scene-file documents and damaged EXR / NanoVDB files.

The contracts: ``parse_scene`` / ``loads_scene`` return a Scene or raise ``SceneFileError``
(never anything else: no OverflowError, RecursionError, MemoryError, numpy warnings turned
errors ...); ``read_exr`` / ``read_nvdb`` return a valid result or raise their own
``ValueError`` subclass naming the file. Each test runs a fixed, small number of examples so
that CI stays fast (``FUZZ_EXAMPLES`` raises it for a longer local hunt).
"""

import copy
import math
import os
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from warp_mas.scene import Scene
from warp_mas.scenefile import (CAMERA_KEYS, GRID_KEYS, LIGHT_COMMON, LIGHT_KEYS, OBJECT_KEYS, RENDER_KEYS,
                                TOP_KEYS, SceneFileError, loads_scene, parse_scene)

from devices import DEVICE

SCENES = Path(__file__).resolve().parent.parent / "scenes"
BUNDLED = {p.name: tomllib.loads(p.read_text(encoding="utf-8")) for p in sorted(SCENES.glob("*.toml"))}
EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "50"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# ----------------------------------------------------------------------------- values

NAMES = sorted(set(TOP_KEYS) | set(GRID_KEYS) | set(RENDER_KEYS) | set(CAMERA_KEYS) | set(LIGHT_COMMON)
               | {k for req, opt in OBJECT_KEYS.values() for k in req + opt}
               | {k for req, opt in LIGHT_KEYS.values() for k in req + opt}
               | set(OBJECT_KEYS) | set(LIGHT_KEYS)
               | {"shape", "material", "object", "keyframes", "frame", "offset", "glass", "opaque", "empty",
                  "bresenham", "exact", "mean", "sum", "x", "y", "z"})

numbers = st.one_of(
    st.integers(-3, 70),
    st.sampled_from([0, 1, -1, 2**31, 2**63 - 1, -(2**63), 10**6, 65536, 65537]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.5, 1.5, 1e300, -1e300, 1e-300, 3.9, 0.999999]),
)
scalars = st.one_of(numbers, st.booleans(), st.sampled_from(NAMES), st.text(max_size=12),
                    st.sampled_from(["nope.png", "nope.npy", "a" * 400, "../", "", "\x00"]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5),
    st.dictionaries(st.sampled_from(NAMES) | st.text(max_size=6), inner, max_size=4)), max_leaves=14)

# small grids, so that accepted documents stay cheap to rasterise and check
valid_shapes = st.lists(st.integers(1, 12), min_size=2, max_size=3)
shapes = st.one_of(valid_shapes, valid_shapes, valid_shapes, valid_shapes,
                   st.lists(st.sampled_from([0, -1, 2**40, 10**6, 1]), min_size=1, max_size=4), values)


def table_of(keys, extra=values):
    return st.dictionaries(st.sampled_from(sorted(keys)) | st.sampled_from(NAMES), extra, max_size=6)


# values that are often nearly right: points in a small grid, colours, counts, material names
points = st.lists(st.floats(-2, 14) | numbers, min_size=1, max_size=4)
fields = st.one_of(points, points, st.lists(st.floats(0, 1), min_size=3, max_size=3), st.integers(0, 20),
                   st.sampled_from(["opaque", "empty", "glass", "x", "z", "none", "inverse_square"]), values)


def kind_table(kind_key, table):
    """A table with a valid kind (``shape`` or ``kind``) and some of that kind's keys."""
    def build(kind):
        required, optional = table[kind]
        keys = set(optional) | ({"material"} if kind_key == "shape" else set(LIGHT_COMMON))
        keys.discard(kind_key)
        return st.fixed_dictionaries({kind_key: st.just(kind), **{k: fields for k in required}},
                                     optional={k: fields for k in sorted(keys)})
    return st.sampled_from(sorted(table)).flatmap(build)


def _document():
    lights = st.lists(kind_table("kind", LIGHT_KEYS) | table_of(set(LIGHT_COMMON)), min_size=1, max_size=3)
    objects = st.lists(kind_table("shape", OBJECT_KEYS), max_size=3)
    keyframe = st.fixed_dictionaries({"frame": st.integers(-1, 12) | numbers, "offset": points})
    track = st.fixed_dictionaries({"object": st.integers(-1, 3), "keyframes": st.lists(keyframe, max_size=3)})
    sections = st.fixed_dictionaries(
        {"grid": st.fixed_dictionaries({"shape": shapes}, optional={
            "voxel_size": st.floats(0.01, 10) | numbers, "origin": points, "background": fields}),
         "lights": lights | values},
        optional={
            "name": st.text("abc_-. ", min_size=1, max_size=8) | values,
            "materials": st.dictionaries(st.sampled_from(["glass", "tint", "opaque"]) | st.text(max_size=5),
                                         st.lists(st.floats(-0.1, 1.1), min_size=3, max_size=3) | values,
                                         max_size=3),
            "objects": objects | values,
            "render": table_of(RENDER_KEYS, fields) | values,
            "animation": st.lists(track, max_size=2) | values,
            "camera": table_of(CAMERA_KEYS, fields) | values,
        })
    return st.one_of(sections, sections, st.dictionaries(st.sampled_from(NAMES), values, max_size=4))


documents = _document()


def _paths(doc, prefix=()):
    """Every (container, key) path of a nested document."""
    out = [prefix]
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for key, value in items:
        out.extend(_paths(value, prefix + (key,)))
    return out


EXTREMES = st.sampled_from([1e300, -1e300, 1e-300, math.inf, -math.inf, math.nan, 0, -1, 2**63 - 1, -(2**63),
                            1e12 + 1, 65537, 0.5])


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _get(doc, path):
    for key in path:
        doc = doc[key]
    return doc


@st.composite
def mutated_scenes(draw):
    """A bundled scene with a few random edits: a value replaced, a key removed or added."""
    name = draw(st.sampled_from(sorted(BUNDLED)))
    doc = copy.deepcopy(BUNDLED[name])
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(_paths(doc)))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "extreme", "extreme", "delete", "add"]))
        if action == "extreme":  # a number somewhere becomes huge, tiny, negative or not finite
            numeric = [p for p in _paths(doc) if p and _is_number(_get(doc, p))]
            if numeric:
                path = draw(st.sampled_from(numeric))
                parent = _get(doc, path[:-1])
            parent[path[-1]] = draw(EXTREMES)
            continue
        if not path:
            continue
        if action == "replace":
            parent[path[-1]] = draw(values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(NAMES))] = draw(values)
        else:
            parent.append(draw(values))
    return name, doc


def _parse(doc, source="<fuzz>"):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow warning is a bug too
        try:
            scene = parse_scene(doc, source=source, base_dir=SCENES)
        except SceneFileError as exc:
            assert source in str(exc)
            return None
    assert isinstance(scene, Scene)
    assert np.all(np.isfinite(scene.absorption))
    return scene


@FUZZ
@given(documents)
def test_random_documents_give_a_scene_or_a_scene_file_error(doc):
    _parse(doc)


@FUZZ
@given(mutated_scenes())
def test_mutated_bundled_scenes_give_a_scene_or_a_scene_file_error(named):
    name, doc = named
    _parse(doc, source=name)


@FUZZ
@given(st.sampled_from(sorted(BUNDLED)), st.data())
def test_edited_toml_text_gives_a_scene_or_a_scene_file_error(name, data):
    text = (SCENES / name).read_text(encoding="utf-8")
    for _ in range(data.draw(st.integers(1, 4))):
        at = data.draw(st.integers(0, len(text)))
        cut = data.draw(st.integers(0, 8))
        insert = data.draw(st.sampled_from(["", "[", "]", "{", "=", "\"", "1e300", "-", "[[lights]]\n", "\n",
                                            "nan", "inf", "0", "[" * 600, "99999999999999999999", "\\u0000"]))
        text = text[:at] + insert + text[at + cut:]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            scene = loads_scene(text, source=name, base_dir=SCENES)
        except SceneFileError as exc:
            assert name in str(exc)
            return
    assert isinstance(scene, Scene)


# ----------------------------------------------------------------------------- damaged files


def _damage(data: bytes, draw) -> bytes:
    """Truncated, or one to three bits flipped, or a run of bytes overwritten."""
    kind = draw(st.sampled_from(["truncate", "flip", "overwrite"]))
    b = bytearray(data)
    if kind == "truncate":
        return bytes(b[:draw(st.integers(0, len(b) - 1))])
    if kind == "flip":
        for _ in range(draw(st.integers(1, 3))):
            k = draw(st.integers(0, len(b) - 1))
            b[k] ^= 1 << draw(st.integers(0, 7))
        return bytes(b)
    k = draw(st.integers(0, len(b) - 1))
    run = draw(st.binary(min_size=1, max_size=16))
    b[k:k + len(run)] = run
    return bytes(b)


@pytest.fixture(scope="module")
def good_files(tmp_path_factory):
    import warp_mas as wm

    folder = tmp_path_factory.mktemp("good")
    lights2 = [wm.PointLight((1.5, 1.5)), wm.PointLight((3.5, 4.5), color=(1, 0.5, 0.2))]
    grid2 = np.zeros((6, 8, 3), np.float32)
    grid2[2:4, 3:5] = 0.5
    result2 = wm.propagate(wm.Scene(grid2, lights2), device=DEVICE)
    grid3 = np.zeros((3, 5, 6, 3), np.float32)
    result3 = wm.propagate(wm.Scene(grid3, [wm.PointLight((1.5, 1.5, 1.5))]), device=DEVICE)
    files = {
        "2d.exr": wm.write_exr(folder / "2d.exr", result2),
        "3d.exr": wm.write_exr(folder / "3d.exr", result3),
        "zip.nvdb": wm.write_nvdb(folder / "zip.nvdb", result3),
        "none.nvdb": wm.write_nvdb(folder / "none.nvdb", result3, codec="none", channel="luminance"),
    }
    return {name: path.read_bytes() for name, path in files.items()}, folder


@FUZZ
@given(st.sampled_from(["2d.exr", "3d.exr"]), st.data())
def test_damaged_exr_reads_or_raises_exr_file_error(good_files, name, data):
    from warp_mas.io.exr import ExrFileError, read_exr

    blobs, folder = good_files
    path = folder / f"damaged_{name}"
    path.write_bytes(_damage(blobs[name], data.draw))
    try:
        out = read_exr(path)
    except ExrFileError as exc:
        assert str(path) in str(exc)
        return
    assert out.shading.dtype == np.float32 and out.shading.ndim in (3, 4) and out.shading.shape[-1] == 3
    assert out.per_light is None or out.per_light.shape[1:] == out.shading.shape


@FUZZ
@given(st.sampled_from(["zip.nvdb", "none.nvdb"]), st.data())
def test_damaged_nvdb_reads_or_raises_nvdb_file_error(good_files, name, data):
    from warp_mas.io.nvdb import NvdbFileError, read_nvdb

    blobs, folder = good_files
    path = folder / f"damaged_{name}"
    path.write_bytes(_damage(blobs[name], data.draw))
    try:
        out = read_nvdb(path, (3, 5, 6), device=DEVICE)
    except NvdbFileError as exc:
        assert str(path) in str(exc)
        return
    assert out.dtype == np.float32 and out.shape[:3] == (3, 5, 6)


@pytest.fixture(scope="module")
def good_masks(tmp_path_factory):
    from PIL import Image

    folder = tmp_path_factory.mktemp("masks")
    rng = np.random.default_rng(5)
    Image.fromarray((rng.random((9, 7)) * 255).astype(np.uint8)).save(folder / "m8.png")
    Image.fromarray((rng.random((9, 7)) * 65535).astype(np.uint16)).save(folder / "m16.png")
    Image.fromarray((rng.random((9, 7, 4)) * 255).astype(np.uint8)).save(folder / "rgba.png")
    np.save(folder / "v.npy", rng.random((4, 5, 6)) < 0.5)
    np.save(folder / "d.npy", rng.random((4, 5, 6)).astype(np.float32))
    return {p.name: p.read_bytes() for p in folder.iterdir()}, folder


@FUZZ
@given(st.sampled_from(["m8.png", "m16.png", "rgba.png", "v.npy", "d.npy"]), st.data())
def test_damaged_mask_files_load_or_raise_a_value_error_naming_them(good_masks, name, data):
    from warp_mas.objects import load_mask

    blobs, folder = good_masks
    path = folder / f"damaged_{name}"
    path.write_bytes(_damage(blobs[name], data.draw))
    ndim = 2 if name.endswith(".png") else 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            mask = load_mask(path, ndim=ndim)
        except ValueError as exc:
            assert str(path) in str(exc) and "\n" not in str(exc)
            return
    assert mask.ndim == ndim and (mask.dtype == bool or (mask.dtype == np.float32 and 0 <= mask.min() <= mask.max() <= 1))
