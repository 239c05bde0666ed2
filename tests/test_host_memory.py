"""Fresh host arrays in transparent huge pages (``warp_mas.host_memory``)."""

import gc
import re
from pathlib import Path

import numpy as np
import pytest

import warp_mas as wm
from warp_mas import host_buffers, host_memory
from warp_mas import threads as th

from devices import DEVICE

THP = Path("/sys/kernel/mm/transparent_hugepage/enabled")


def huge_page_bytes(array: np.ndarray) -> int:
    """Bytes in transparent huge pages of the mappings that hold ``array``, as the kernel reports
    them in ``/proc/self/smaps`` (``AnonHugePages``), at most ``array.nbytes`` (neighbouring
    mappings may be merged into one)."""
    start = array.__array_interface__["data"][0]
    end = start + array.nbytes
    total, inside = 0, False
    with open("/proc/self/smaps") as smaps:
        for line in smaps:
            head = line.split(None, 1)[0]
            if "-" in head and not head.endswith(":"):
                lo, hi = (int(v, 16) for v in head.split("-"))
                inside = lo < end and start < hi
            elif inside and head == "AnonHugePages:":
                total += int(line.split()[1]) * 1024
    return min(total, array.nbytes)


def thp_mode() -> str | None:
    """The bracketed mode of the kernel's transparent huge pages, or None where there are none."""
    try:
        found = re.search(r"\[(\w+)\]", THP.read_text())
    except OSError:
        return None
    return found.group(1) if found else None


@pytest.mark.parametrize("shape, dtype", [((7,), np.float32), ((3, 1 << 19), np.int64), ((1, 1 << 20, 4), np.int64)])
def test_fresh_arrays_are_zero_contiguous_and_writable(shape, dtype):
    a = host_memory.zeros(shape, dtype)
    assert a.shape == shape and a.dtype == dtype and a.flags.c_contiguous and a.flags.writeable
    assert not a.any()
    a[...] = 3
    assert (a == 3).all()


def test_a_large_array_keeps_its_mapping_alive():
    a = host_memory.zeros((1 << 21,), np.float32)  # 8 MB: a mapping of its own
    view = a[5:10]
    del a
    gc.collect()
    view[:] = 2.5  # the mapping is still there: writing through a view of it is safe
    assert (view == 2.5).all()


def test_without_advice_it_is_plain_numpy(monkeypatch):
    monkeypatch.setattr(host_memory, "ADVISE_HUGE_PAGES", False)
    a = host_memory.zeros((1 << 21,), np.float32)
    assert a.base is None and a.flags.owndata and not a.any()


@pytest.mark.skipif(thp_mode() not in ("always", "madvise"), reason="transparent huge pages are off here")
def test_large_host_buffers_get_huge_pages():
    host_buffers.release()
    board = host_buffers.take((1, 1 << 20, 4), np.int64, zero=True)  # 32 MB, as a blackboard
    board.fill(1)  # first touch
    assert huge_page_bytes(board) >= 2 << 20
    scratch = th.take_buffer((1 << 20, 4), np.int64)
    scratch.fill(1)
    assert huge_page_bytes(scratch) >= 2 << 20
    del board
    host_buffers.release()


def test_huge_pages_change_no_result(monkeypatch):
    """The blackboard and shading arrays of a 256^2 grid (2 MB and more: kept by
    ``host_buffers``) in advised mappings or in NumPy's: the same bits."""
    scene = wm.Scene(np.full((256, 256, 3), 0.02, np.float32), [wm.PointLight((130.0, 90.0))])
    results = []
    for advise in (False, True):
        monkeypatch.setattr(host_memory, "HUGE_BYTES", 1 << 12)  # even this small scene's arrays
        monkeypatch.setattr(host_memory, "ADVISE_HUGE_PAGES", advise)
        host_buffers.release()
        r = wm.propagate(scene, "bresenham", device=DEVICE, threads=2)
        results.append((r.shading.copy(), r.blackboard.records.numpy().copy()))
    host_buffers.release()
    for a, b in zip(*results):
        np.testing.assert_array_equal(a, b)
