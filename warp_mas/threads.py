"""CPU execution layer: one Warp launch split over a pool of Python threads.

Warp (1.19) runs a CPU launch's whole grid on the calling thread, and releases the GIL while it
runs, so launches of the same kernel from several Python threads, each over a slice of the
grid, run on several cores at once. :func:`parallel_launch` does that for one launch; on a GPU
it is a plain ``wp.launch``.

How a launch is split
---------------------
The launch grid is cut along one axis (``split_axis``) into pieces ``[lo, hi)``. A piece is
launched with that axis ``hi - lo`` long and either

* ``sliced`` arguments cut to ``[lo:hi]`` along a given array axis (an id list such as
  ``ray_ids``, or an output indexed by the launch index), or
* an ``offset`` parameter set to ``lo`` (the kernel adds it to its launch index).

What makes the pieces safe to run at once is what they write. CPU atomics are plain
read-modify-writes, so no two threads may write the same memory:

* **Gathers** (each launch index writes its own elements) need nothing more; the pieces are
  handed out to the threads as they become free, several per thread for balance.
* **Additive scatters** (``partial`` outputs, written only with ``+=`` / atomic adds): every
  thread but the caller's gets its own zeroed copy of each such output, and the copies are
  added into the output afterwards, split by element over the threads. For **integer**
  outputs (the fixed-point blackboard records) the sum is exact in any order, so the pieces
  are simply spread over the threads. For **float** outputs (gradients) a sum depends on its
  order: there the caller fixes the number of ``pieces`` (from the problem, never from the
  thread count), each piece gets its own buffer, and the buffers are added in piece order.

Either way the result is bit-identical for every thread count. The scratch buffers are kept
for the next launch of the same shape (:func:`release_buffers` frees them); they are zero
whenever they are not in use (the reduction zeroes what it has read).

The thread count
----------------
``threads=None`` means :func:`default_threads`: the ``WARP_MAS_THREADS`` environment variable,
else every CPU this process may run on (``os.sched_getaffinity``). Warp is imported only when
something is launched, so ``resolve_threads`` and ``check_threads`` are cheap to import.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from numbers import Integral

import numpy as np

#: The environment variable that sets the default thread count.
ENV_THREADS = "WARP_MAS_THREADS"

#: Pieces handed out per thread for gathers (dynamic balance against uneven rows or rays).
PIECES_PER_THREAD = 4

#: Scratch buffers kept between launches, in bytes at most.
KEEP_BYTES = 256 << 20


def check_threads(threads, name: str = "threads") -> int | None:
    """``threads`` as an int (None stays None); TypeError / ValueError naming ``name``."""
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, Integral):
        raise TypeError(f"{name} must be a positive int or None, got {threads!r}")
    if threads < 1:
        raise ValueError(f"{name} must be >= 1, got {threads!r}")
    return int(threads)


def available_cpus() -> int:
    """CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def default_threads() -> int:
    """``WARP_MAS_THREADS`` if set (a positive integer), else :func:`available_cpus`."""
    value = os.environ.get(ENV_THREADS, "").strip()
    if not value:
        return available_cpus()
    try:
        number = int(value)
    except ValueError:
        raise ValueError(f"environment variable {ENV_THREADS} must be a positive integer, got {value!r}") from None
    if number < 1:
        raise ValueError(f"environment variable {ENV_THREADS} must be >= 1, got {value!r}")
    return number


def resolve_threads(threads=None) -> int:
    """The thread count to use: ``threads`` validated, or :func:`default_threads`."""
    threads = check_threads(threads)
    return default_threads() if threads is None else threads


def enough_lights(n_lights: int, threads: int) -> bool:
    """Whether a scatter over ``(light, ray)`` splits by light: every thread then writes only
    its own lights' records (no scratch copies), which pays when the lights spread evenly."""
    return threads > 1 and n_lights >= threads and (n_lights % threads == 0 or n_lights >= 4 * threads)


#: The least work worth handing to one more thread (:func:`threads_for`), per kind of launch:
#: ``ray_steps`` (a Bresenham cast: rays x their longest possible walk), ``segments`` (the exact
#: gather: lights x cells), ``cells`` (the shading: lights x cells) and ``bytes`` (zeroing a
#: buffer). Below it the split's fixed costs (waking an
#: idle core, one launch per piece, each holding the GIL while Warp packs its arguments, the
#: scratch buffers) take more than the second core gives. Measured on the 2-core test machine,
#: whole ``propagate`` of the 2D room with one light, two threads against one: with every launch
#: split, 0.31x at 64^2, 0.64x at 256^2, 0.9x at 384^2, 1.1-1.2x at 512^2; with these grains
#: 1.0-1.1x up to 384^2 (one thread) and 1.15x at 512^2 (two). Exact mode, every launch split:
#: 0.82x at 64^2, 1.2x at 128^2 (each segment walks many cells, so it pays sooner).
GRAIN = {"ray_steps": 3 << 17, "segments": 1 << 13, "cells": 1 << 17, "bytes": 4 << 20}


def threads_for(work: int, kind: str, threads: int) -> int:
    """``threads``, or fewer where ``work`` (of ``kind``, a key of :data:`GRAIN`) gives each
    thread less than its grain: at least 1. The result never depends on it (every split is
    bit-identical), only the time."""
    return int(max(1, min(int(threads), int(work) // GRAIN[kind])))


#: Scratch memory one float scatter may use for its fixed pieces (see :func:`float_pieces`).
FLOAT_SCRATCH_BYTES = 256 << 20


def float_pieces(buffer_bytes: int, most: int = 16) -> int:
    """The fixed number of pieces of a float scatter into an output of ``buffer_bytes``: at most
    ``most``, and no more than ``FLOAT_SCRATCH_BYTES`` of copies. It depends on the problem
    only, never on the thread count, so the sums come out the same for every thread count (and
    at most that many threads share the scatter)."""
    return int(max(1, min(most, FLOAT_SCRATCH_BYTES // max(1, int(buffer_bytes)))))


# --------------------------------------------------------------------------- the pool

_pool_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0


def _executor(workers: int) -> ThreadPoolExecutor:
    """A process-wide pool with at least ``workers`` threads (grown, never shrunk)."""
    global _pool, _pool_size
    with _pool_lock:
        if _pool is None or _pool_size < workers:
            old = _pool
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="warp_mas")
            _pool_size = workers
            if old is not None:
                old.shutdown(wait=False)
        return _pool


def run_workers(work, threads: int):
    """Call ``work(worker)`` for ``worker`` in ``range(threads)``, worker 0 on this thread, the
    others on the pool; wait for all and re-raise the first error."""
    if threads <= 1:
        work(0)
        return
    futures = [_executor(threads - 1).submit(work, w) for w in range(1, threads)]
    error = None
    try:
        work(0)
    except BaseException as exc:  # noqa: BLE001 - re-raised below, after the others finish
        error = exc
    for future in futures:
        try:
            future.result()
        except BaseException as exc:  # noqa: BLE001
            error = error or exc
    if error is not None:
        raise error


def run_pieces(count: int, piece, workers: int):
    """Call ``piece(worker, k)`` for ``k`` in ``range(count)``, each ``k`` once, on ``workers``
    threads that take the next ``k`` whenever they finish one (``worker`` is the thread's
    number, 0 the caller's: a thread may keep per-thread buffers by it)."""
    lock, cursor = threading.Lock(), [0]

    def work(worker):
        while True:
            with lock:
                k = cursor[0]
                cursor[0] += 1
            if k >= count:
                return
            piece(worker, k)

    run_workers(work, max(1, min(workers, count)))


#: Rows per piece of :func:`by_rows` (elementwise NumPy work: large enough that the GIL, which
#: NumPy releases inside a ufunc, is held for a small part of it).
ROWS_PER_PIECE = 1 << 16


def by_rows(fn, n_rows: int, threads: int):
    """Call ``fn(lo, hi)`` over ``[0, n_rows)`` in slices on ``threads`` threads: for elementwise
    NumPy work into an output's own rows (the same result for any split)."""
    ranges = bounds(n_rows, max(1, -(-n_rows // ROWS_PER_PIECE)))
    run_pieces(len(ranges), lambda _worker, k: fn(*ranges[k]), threads)


def bounds(n: int, pieces: int) -> list[tuple[int, int]]:
    """``pieces`` (at most ``n``) contiguous ranges covering ``[0, n)``, sizes within one."""
    pieces = max(1, min(int(pieces), int(n)))
    edges = [n * i // pieces for i in range(pieces + 1)]
    return [(edges[i], edges[i + 1]) for i in range(pieces)]


# --------------------------------------------------------------------------- scratch buffers

_buffers_lock = threading.Lock()
_buffers: dict[tuple, list[np.ndarray]] = {}


def take_buffer(shape: tuple, dtype) -> np.ndarray:
    """A zeroed host buffer: a kept one (zero by invariant) or a fresh one
    (``warp_mas.host_memory.zeros``)."""
    key = (tuple(shape), np.dtype(dtype).str)
    with _buffers_lock:
        kept = _buffers.get(key)
        if kept:
            return kept.pop()
    from .host_memory import zeros

    return zeros(shape, dtype)


def give_back_buffer(buffer: np.ndarray):
    """Keep a zeroed buffer for later (while the kept total stays under ``KEEP_BYTES``)."""
    key = (buffer.shape, buffer.dtype.str)
    with _buffers_lock:
        held = sum(b.nbytes for kept in _buffers.values() for b in kept)
        if held + buffer.nbytes <= KEEP_BYTES:
            _buffers.setdefault(key, []).append(buffer)


def release_buffers():
    """Free the scratch buffers kept between launches."""
    with _buffers_lock:
        _buffers.clear()


def kept_bytes() -> int:
    """Bytes of scratch buffers kept between launches."""
    with _buffers_lock:
        return sum(b.nbytes for kept in _buffers.values() for b in kept)


# --------------------------------------------------------------------------- parallel_launch


def _arg_index(kernel, name: str) -> int:
    labels = [a.label for a in kernel.adj.args]
    if name not in labels:
        raise KeyError(f"kernel {kernel.key} has no parameter {name!r} (has {labels})")
    return labels.index(name)


def _is_float(dtype) -> bool:
    import warp as wp

    return bool(wp.types.type_is_float(getattr(dtype, "_wp_scalar_type_", dtype)))


def _slice_along(array, axis: int, lo: int, hi: int):
    index = (slice(None),) * axis + (slice(lo, hi),)
    return array[index]


def _reduce_into(outs: list, parts: list[list], threads: int):
    """``outs[i] += parts[i][0] + parts[i][1] + ...`` elementwise, in that order, zeroing the
    parts as they are read; split by element over ``threads``."""
    views = []
    for out, part_list in zip(outs, parts):
        target = out.numpy()
        if not target.flags.c_contiguous:
            raise ValueError("a partial output must be a contiguous array")
        views.append((target.reshape(-1), [p.reshape(-1) for p in part_list]))
    total = max(len(t) for t, _ in views)
    # slices of about 256 KiB per array keep the parts in cache between the add and the zeroing
    step = max(1, (1 << 18) // max(1, max(t.itemsize for t, _ in views)))
    slices = [(lo, min(lo + step, total)) for lo in range(0, total, step)]

    def add(_worker, k):
        lo, hi = slices[k]
        for target, part_list in views:
            if lo >= len(target):
                continue
            t = target[lo:hi]
            for p in part_list:
                q = p[lo:hi]
                np.add(t, q, out=t)
                q.fill(0)

    run_pieces(len(slices), add, threads)


def parallel_launch(kernel, dim, inputs, outputs=(), *, device, threads=None, split_axis: int = 0,
                    sliced: dict | None = None, offset: str | None = None, partial: tuple = (),
                    pieces: int | None = None, balance: int = PIECES_PER_THREAD, record_tape: bool = True):
    """``wp.launch(kernel, dim, inputs, outputs, device)``, split over CPU threads.

    Parameters
    ----------
    kernel, dim, inputs, outputs, device, record_tape
        As for ``wp.launch``; ``dim`` a tuple.
    threads : int, optional
        CPU threads (default :func:`default_threads`). Ignored on a GPU.
    split_axis : int
        The launch axis that is cut into pieces.
    sliced : dict, optional
        Parameter name -> array axis: that argument is cut to ``[lo:hi]`` along that axis for
        the piece ``[lo, hi)`` (it is indexed by the launch index of ``split_axis``).
    offset : str, optional
        Name of an int parameter that receives ``lo`` (the kernel adds it to its index).
    partial : tuple of str
        Outputs written only additively (``+=``, atomic adds): threads other than the caller's
        (or, with ``pieces``, pieces other than the first) write their own zeroed copies, added
        in afterwards.
    pieces : int, optional
        A fixed number of pieces with one buffer each, added in order: required when a
        ``partial`` output is a float array, so that the sum's order never depends on the
        thread count. Choose it from the problem size only.
    balance : int
        Pieces per thread otherwise (``PIECES_PER_THREAD``: threads that finish early take
        more); 1 where every index costs the same (the shading's rows), since each piece is a
        launch of its own (at 2D 512^2 the shading on two threads took 0.75-1.1x the time of one
        in 8 pieces, 1.25-1.35x in 2).

    Every piece sees exactly the values a whole launch would give it; with the partial sums
    added in a fixed order (integers: any order) the outputs are the same for every thread
    count.
    """
    import warp as wp

    dim = tuple(int(d) for d in (dim if isinstance(dim, (tuple, list)) else (dim,)))
    args = list(inputs) + list(outputs)
    n_in = len(inputs)
    device = wp.get_device(device)
    extent = dim[split_axis]
    threads = resolve_threads(threads) if device.is_cpu else 1
    partial_idx = [_arg_index(kernel, name) for name in partial]
    float_partial = any(_is_float(args[i].dtype) for i in partial_idx)
    if float_partial and pieces is None:
        raise ValueError(f"kernel {kernel.key}: a float partial output needs a fixed number of pieces")
    sliced_idx = {_arg_index(kernel, name): axis for name, axis in (sliced or {}).items()}
    offset_idx = None if offset is None else _arg_index(kernel, offset)

    def launch(lo: int, hi: int, replaced: dict | None = None):
        piece_args = list(args)
        for i, axis in sliced_idx.items() if (lo, hi) != (0, extent) else ():  # the whole range: no views
            piece_args[i] = _slice_along(piece_args[i], axis, lo, hi)
        if offset_idx is not None:
            piece_args[offset_idx] = int(lo)
        for i, array in (replaced or {}).items():
            piece_args[i] = array
        piece_dim = dim[:split_axis] + (hi - lo,) + dim[split_axis + 1:]
        wp.launch(kernel, dim=piece_dim, inputs=piece_args[:n_in], outputs=piece_args[n_in:], device=device,
                  record_tape=record_tape)

    if extent == 0 or any(d == 0 for d in dim):
        return
    if not device.is_cpu or (threads == 1 and not (pieces and pieces > 1 and float_partial)):
        launch(0, extent)
        return
    wp.load_module(kernel.module, device=device)  # compile / load once, before any thread launches

    def scratch(i):
        template = args[i].numpy()
        host = take_buffer(template.shape, template.dtype)
        return host, wp.array(host, dtype=args[i].dtype, device=device, copy=False)

    if float_partial:
        ranges = bounds(extent, pieces)
        buffers = {k: {i: scratch(i) for i in partial_idx} for k in range(1, len(ranges))}

        def piece(_worker, k):  # piece k into its own buffers (piece 0 into the outputs)
            launch(*ranges[k], {i: buffers[k][i][1] for i in partial_idx} if k else None)

        workers = min(threads, len(ranges))
    else:
        workers = min(threads, extent)
        ranges = bounds(extent, workers * max(1, int(balance)) if not partial_idx or workers > 1 else 1)
        buffers = {w: {i: scratch(i) for i in partial_idx} for w in range(1, workers)} if partial_idx else {}

        def piece(worker, k):  # into the thread's own buffers (the caller's: into the outputs)
            launch(*ranges[k], {i: buffers[worker][i][1] for i in partial_idx} if worker and partial_idx else None)

    run_pieces(len(ranges), piece, workers)
    if partial_idx and buffers:
        order = sorted(buffers)
        _reduce_into([args[i] for i in partial_idx], [[buffers[k][i][0] for k in order] for i in partial_idx],
                     threads)
        for k in order:
            for i in partial_idx:
                give_back_buffer(buffers[k][i][0])
