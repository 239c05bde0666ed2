"""Host (CPU) arrays reused from one call to the next.

A fresh large NumPy array costs a page fault per 4 KiB page the first time each page is
written (with the kernel zeroing it), which on a 512^2 grid is a large part of a whole
``propagate``. The arrays handed out here (the blackboard records, the shading outputs) are
remembered; a later call takes one of the same shape and type back once nothing else refers to
it any more: no ``Result``, Warp array or NumPy view of it is alive (its reference count says
so). An array that is still in use is never handed out twice.

At most :data:`KEEP_BYTES` are remembered; :func:`release` forgets them all.
"""

from __future__ import annotations

import sys
import threading

import numpy as np

from . import host_memory

#: Bytes of arrays remembered at most (arrays in use by a Result count too).
KEEP_BYTES = 256 << 20

#: Arrays smaller than this are not worth remembering.
MIN_BYTES = 1 << 20

_lock = threading.Lock()
_kept: list[np.ndarray] = []


def _free_at(i: int) -> bool:
    """Whether ``_kept[i]`` is referred to by nothing but the list (``getrefcount`` counts
    the list and its own argument)."""
    return sys.getrefcount(_kept[i]) <= 2


def take(shape, dtype, *, zero: bool, threads: int = 1) -> np.ndarray:
    """A C-contiguous array of ``shape`` and ``dtype``: a remembered one that is free (zeroed
    when ``zero``, in slices on ``threads`` threads), else a new zeroed one
    (``warp_mas.host_memory.zeros``: in huge pages where the system offers them). It is
    remembered for later."""
    shape = tuple(int(n) for n in shape)
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape)) * dtype.itemsize
    if nbytes < MIN_BYTES:
        return np.zeros(shape, dtype) if zero else np.empty(shape, dtype)
    with _lock:
        for i in range(len(_kept)):
            if _kept[i].shape == shape and _kept[i].dtype == dtype and _free_at(i):
                array = _kept[i]
                break
        else:
            array = None
            held = sum(a.nbytes for a in _kept)
            if held + nbytes > KEEP_BYTES:  # forget free arrays, oldest first, to make room
                i = 0
                while i < len(_kept) and held + nbytes > KEEP_BYTES:
                    if _free_at(i):
                        held -= _kept.pop(i).nbytes
                    else:
                        i += 1
            fresh = host_memory.zeros(shape, dtype)  # zero either way (huge pages where offered)
            if held + nbytes <= KEEP_BYTES:
                _kept.append(fresh)
            return fresh
    if zero:
        fill_zero(array, threads)
    return array


def fill_zero(array: np.ndarray, threads: int = 1):
    """Zero a C-contiguous array, in one contiguous slice per thread (``ndarray.fill`` releases
    the GIL; two threads zero 64 MB in 3.5 ms instead of 5.2 ms on the 2-core test machine, whose
    memory bandwidth is what limits it), one thread per ``GRAIN["bytes"]`` at most
    (``warp_mas.threads.threads_for``)."""
    from .threads import bounds, run_pieces, threads_for

    flat = array.reshape(-1)
    pieces = bounds(flat.shape[0], threads_for(array.nbytes, "bytes", max(1, int(threads))))
    run_pieces(len(pieces), lambda _worker, k: flat[pieces[k][0]:pieces[k][1]].fill(0), len(pieces))


def release():
    """Forget every remembered array (those still in use live on with their users)."""
    with _lock:
        _kept.clear()


def kept_bytes() -> int:
    """Bytes of the arrays remembered now."""
    with _lock:
        return sum(a.nbytes for a in _kept)
