"""The incremental change log's byte count against bytes computed here from what each record
must hold: the changed cells' flat indices (int32), their absorption before and after (3 float32
each), the boxes (two 3D int64 corners each), the recomputed rays or cells per light (int32) and,
for scenes with objects, every object's offset before and after (float64)."""

import numpy as np
import pytest

import warp_mas as wm
from warp_mas.incremental import Propagator
from warp_mas.objects import Box, rasterize

from devices import DEVICE


def grid_scene():
    a = np.zeros((30, 40, 3), np.float32)
    a[10:14, 12:20] = (0.3, 0.6, 0.1)
    return wm.Scene(absorption=a, lights=[wm.PointLight(position=(2.5, 3.5)), wm.PointLight(position=(27.2, 35.1))])


@pytest.mark.parametrize("method", ["bresenham", "exact"])
def test_change_record_bytes_of_a_grid_update(method):
    scene = grid_scene()
    prop = Propagator(scene, method, device=DEVICE)
    prop.run()
    new = scene.absorption.copy()
    changed = [(5, 5), (5, 6), (20, 30), (21, 30), (22, 31)]
    for cell in changed:
        new[cell] = (0.5, 0.5, 0.5)
    prop.update(new)
    prop.run()
    (record,) = prop.history
    flat = sorted(np.ravel_multi_index(tuple(np.array(changed).T), scene.shape).tolist())
    assert sorted(record.cells.tolist()) == flat
    selected = [int(ids.shape[0]) for ids in record.selection]
    assert len(selected) == 2 and sum(selected) > 0
    expected = len(changed) * (4 + 3 * 4 + 3 * 4) + len(record.boxes) * 2 * 3 * 8 + 4 * sum(selected)
    assert record.nbytes == expected
    assert prop.memory_breakdown()["change_log"] == expected


def test_change_record_bytes_with_object_offsets():
    a = np.zeros((24, 30, 3), np.float32)
    objects = [Box(min=(8, 8), max=(12, 14)), Box(min=(16, 20), max=(18, 26), material=(0.2, 0.2, 0.2))]
    scene = wm.Scene(absorption=rasterize(objects, a.shape[:-1]), lights=[wm.PointLight(position=(2.5, 2.5))],
                     objects=objects)
    prop = Propagator(scene, "exact", device=DEVICE)
    prop.run()
    prop.move_object(0, (1.0, 0.0))
    prop.run()
    (record,) = prop.history
    n_cells = len(record.cells)
    assert n_cells == 2 * 6  # the box's first row empties, a new last row fills (6 cells each)
    offsets = 2 * len(objects) * 2 * 8  # before and after, (n_objects, 2) float64
    expected = n_cells * (4 + 24) + len(record.boxes) * 48 + offsets + 4 * int(record.selection[0].shape[0])
    assert record.nbytes == expected
