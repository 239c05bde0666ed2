"""Every range check of the scene-file reader, each on its own: deleting one of them, or giving
it a plain message, fails here. The error must be a ``ValueError`` naming the file, the dotted
key and the value (``SceneFileError``, with ``.key`` set)."""

import numpy as np
import pytest

from warp_mas.scenefile import SceneFileError, load_scene

GRID_2D = '[grid]\nshape = [12, 16]\n\n[[lights]]\nposition = [1.5, 1.5]\n'
GRID_3D = '[grid]\nshape = [8, 10, 12]\n\n[[lights]]\nposition = [1.5, 1.5, 1.5]\n'
CYLINDER = '[[objects]]\nshape = "cylinder"\nstart = [1, 1, 1]\nend = [6, 6, 6]\nradius = {}\n'
MASK = '[[objects]]\nshape = "mask"\npath = "mask.npy"\nthreshold = {}\n'

CASES = [
    # (id, text, key, value, accepted neighbour)
    ("samples above 4096", GRID_2D + "[render]\nmethod = \"exact\"\nsamples = 4097\n", "render.samples", 4097,
     GRID_2D + "[render]\nmethod = \"exact\"\nsamples = 4096\n"),
    ("samples zero", GRID_2D + "[render]\nmethod = \"exact\"\nsamples = 0\n", "render.samples", 0, GRID_2D + "[render]\nmethod = \"exact\"\nsamples = 1\n"),
    ("cylinder radius zero", GRID_3D + CYLINDER.format(0), "objects[0].radius", 0, GRID_3D + CYLINDER.format(0.5)),
    ("cylinder radius negative", GRID_3D + CYLINDER.format(-1), "objects[0].radius", -1,
     GRID_3D + CYLINDER.format(1)),
    ("mask threshold above 1", GRID_2D + MASK.format(1.5), "objects[0].threshold", 1.5, GRID_2D + MASK.format(1)),
    ("mask threshold below 0", GRID_2D + MASK.format(-0.1), "objects[0].threshold", -0.1, GRID_2D + MASK.format(0)),
    ("frames zero", GRID_2D + "[render]\nframes = 0\n", "render.frames", 0, GRID_2D + "[render]\nframes = 1\n"),
    ("material negative", GRID_2D.replace("[[lights]]", "[materials]\nsoot = [0.1, -0.2, 0.1]\n\n[[lights]]"),
     "materials.soot", [0.1, -0.2, 0.1],
     GRID_2D.replace("[[lights]]", "[materials]\nsoot = [0.1, 0, 0.1]\n\n[[lights]]")),
    ("material above 1", GRID_2D.replace("[[lights]]", "[materials]\nsoot = [0.1, 1.01, 0.1]\n\n[[lights]]"),
     "materials.soot", [0.1, 1.01, 0.1],
     GRID_2D.replace("[[lights]]", "[materials]\nsoot = [0.1, 1, 0.1]\n\n[[lights]]")),
    ("table material absorption negative",
     GRID_2D.replace("[[lights]]", "[materials]\nsoot = { absorption = [0.1, -0.2, 0.1] }\n\n[[lights]]"),
     "materials.soot", None, None),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_range_check_names_file_key_and_value(tmp_path, case):
    _, text, key, value, neighbour = case
    np.save(tmp_path / "mask.npy", np.ones((3, 4), bool))
    path = tmp_path / "ranges.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        load_scene(path)
    err = info.value
    if "table material" in case[0] and not isinstance(err, SceneFileError):
        pytest.fail(f"plain {type(err).__name__}: {err}")
    assert isinstance(err, SceneFileError), f"plain {type(err).__name__}: {err}"
    message = str(err)
    assert str(path) in message and key in message, message
    assert err.key is not None and err.key.startswith(key)
    if value is not None:
        assert repr(value) in message
    if neighbour is not None:  # the bound itself is accepted: the check is where it says
        path.write_text(neighbour)
        load_scene(path)
