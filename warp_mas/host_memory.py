"""Fresh host arrays backed by transparent huge pages where the system offers them.

The Bresenham deposit adds a 32-byte record into a scattered cell at every step, so its accesses
jump across a blackboard of tens or hundreds of MB. With 4 KiB pages, nearly every jump needs a
TLB entry the core no longer holds, and in a virtual machine each page walk costs even more
(the guest's and the host's page tables). The same blackboard in 2 MiB pages needs 512 times
fewer entries.

Linux backs an anonymous mapping with huge pages where the mapping asks for them
(``madvise(MADV_HUGEPAGE)``) and ``/sys/kernel/mm/transparent_hugepage/enabled`` is ``always``
or ``madvise`` (the usual default). :func:`zeros` makes such a mapping for arrays of at least
:data:`HUGE_BYTES`; anywhere else (another system, huge pages off, a small array) it is
``np.zeros``. Either way the array starts at zero: the kernel zeroes each page on its first
touch, a huge page at a time.

Measured on the 2-core test machine (AMD EPYC guest, THP ``madvise``), one blackboard in each
kind of page, alternated in one process: the 3D 128^3 cast 1.04-1.09x faster, the 2D 1024^2
cast 1.08-1.2x; zeroing and shading (which stream memory in order) unchanged.
"""

from __future__ import annotations

import mmap

import numpy as np

#: Arrays from this size up are given huge pages (where the system offers them).
HUGE_BYTES = 4 << 20

#: Set to False to allocate every array with ``np.zeros`` (no ``madvise``).
ADVISE_HUGE_PAGES = True


def _advisable() -> bool:
    return ADVISE_HUGE_PAGES and hasattr(mmap, "MADV_HUGEPAGE") and hasattr(mmap, "MAP_ANONYMOUS")


def zeros(shape, dtype) -> np.ndarray:
    """A new C-contiguous zeroed array: an anonymous mapping advised for huge pages when it
    holds at least :data:`HUGE_BYTES` (Linux), else ``np.zeros``. The mapping is unmapped when
    the array (and every view of it) is gone."""
    shape = tuple(int(n) for n in (shape if isinstance(shape, (tuple, list)) else (shape,)))
    dtype = np.dtype(dtype)
    count = int(np.prod(shape, dtype=np.int64))
    nbytes = count * dtype.itemsize
    if nbytes < HUGE_BYTES or not _advisable():
        return np.zeros(shape, dtype)
    region = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    try:
        region.madvise(mmap.MADV_HUGEPAGE)
    except OSError:  # a kernel without transparent huge pages: ordinary pages, still zero
        pass
    return np.frombuffer(region, dtype=dtype, count=count).reshape(shape)

