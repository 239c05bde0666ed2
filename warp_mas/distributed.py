"""Lights and animation frames on a Dask cluster (``dask.distributed``).

Two kinds of work split cleanly over the workers of a cluster:

* **lights** -- each light's hard shading is independent of the others', and their combined
  shading is a sum. :func:`propagate_on` scatters the scene to every worker once, sends the
  lights out in contiguous batches, and adds the batches' combined shadings in a tree of
  reduction tasks on the workers. The sums are the fixed-point integers of
  ``warp_mas.kernels.shading`` (one scale for all the scene's lights), so any grouping of the
  lights and any order of the additions gives the shading of a local ``wm.propagate`` bit for
  bit;
* **frames** -- an animation splits into contiguous ranges of frames. :func:`animate_on` gives
  each range to one task: an incremental :class:`~warp_mas.incremental.Propagator` that starts
  with a full propagation of the range's first frame.

Each task runs on its worker's own Warp device: ``device=None`` lets every worker take Warp's
default (its GPU where it has one -- ``dask-cuda`` gives each worker one -- else its CPU).
A task sets ``WARP_MAS_THREADS=1`` unless the worker's environment sets it: one Dask thread, one
CPU thread, so that ``n_workers * threads_per_worker`` tasks share the cores without
oversubscribing them.

Faults: the tasks are pure (their result depends on their arguments only; an animation task's
files are written under a name of its own and published by the client once every task has
succeeded), so when a worker dies the scheduler runs its tasks again elsewhere and each batch
of lights still enters the reduction exactly once.

``dask.distributed`` is an optional dependency (``pip install "warp-mas[distributed]"``),
imported only by these functions.
"""

from __future__ import annotations

import math
import os
import time
import uuid
from pathlib import Path

import numpy as np

__all__ = ["propagate_on", "animate_on", "light_batches", "frame_chunks", "gather_bytes", "check_client"]

#: Batches per worker when ``batch_lights`` is not given: a little slack for uneven workers.
BATCHES_PER_WORKER = 2

#: The most memory one task's blackboard, per-light shadings and fixed-point sums may take
#: on a worker: batches are made small enough to fit (see ``docs/distributed.md``).
TASK_BYTES = 1 << 30


def check_client(client):
    """``client`` if it is a ``dask.distributed.Client``; a clear error if it is not, or if
    Dask is not installed."""
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("client= needs dask.distributed: pip install 'warp-mas[distributed]'") from None
    if not isinstance(client, Client):
        raise TypeError(f"client must be a dask.distributed.Client, got {type(client).__name__}")
    return client


def _n_workers(client) -> int:
    workers = client.scheduler_info().get("workers", {})
    if not workers:
        raise ValueError(f"the Dask cluster at {client.scheduler.address} has no workers")
    return len(workers)


def light_batches(n_lights: int, n_workers: int, n_cells: int, batch_lights: int | None = None,
                  task_bytes: int = TASK_BYTES) -> list[tuple[int, int]]:
    """Contiguous ``(lo, hi)`` ranges of lights, one per task.

    ``batch_lights`` lights per task if given; else about ``BATCHES_PER_WORKER`` tasks per
    worker, and never more lights than a task's blackboard and per-light shadings (44 bytes
    per light and cell) fit in ``task_bytes``."""
    if batch_lights is None:
        batch_lights = math.ceil(n_lights / (BATCHES_PER_WORKER * max(1, n_workers)))
        batch_lights = min(batch_lights, max(1, task_bytes // max(1, n_cells * 44)))
    if isinstance(batch_lights, bool) or not isinstance(batch_lights, int) or batch_lights < 1:
        raise ValueError(f"batch_lights must be an int >= 1, got {batch_lights!r}")
    return [(lo, min(lo + batch_lights, n_lights)) for lo in range(0, n_lights, batch_lights)]


def gather_bytes(n_lights: int, n_cells: int, per_light: bool) -> int:
    """Memory on the client for the gathered result: the combined shading (float32 RGB) and
    the fixed-point sums (int64 RGB), plus every light's shading (float32 RGB) with
    ``per_light``."""
    return n_cells * (12 + 24) + (n_lights * n_cells * 12 if per_light else 0)


def _available_bytes() -> int:
    import psutil  # a dependency of dask.distributed

    return int(psutil.virtual_memory().available)


# -- on the workers -----------------------------------------------------------------------------

#: The worker's device copy of the scene it was last given: ``(scene, device, DeviceScene)``.
#: Tasks of one run share it (the scene object is the scattered one, the same for every task on
#: that worker), so the grids are uploaded once per worker, not once per task.
_CACHE: dict = {}


def _worker_setup():
    os.environ.setdefault("WARP_MAS_THREADS", "1")
    from .quiet import quiet_warp

    quiet_warp()


def _device_scene(scene, device, method: str):
    """The worker's ``DeviceScene`` of ``scene`` on ``device``, with the grids ``method`` needs
    built before any light subset is taken (subsets share them)."""
    from .device_scene import DeviceScene

    entry = _CACHE.get("entry")
    if entry is None or entry[0] is not scene or entry[1] != device:
        _CACHE.pop("entry", None)  # drop the last scene's device arrays first
        entry = (scene, device, DeviceScene(scene, device))
        _CACHE["entry"] = entry
    dscene = entry[2]
    if method == "bresenham":
        _ = dscene.transmission, dscene.all_rays
    else:
        _ = dscene.extinction, dscene.bricks, dscene.all_cells
    return dscene


def _light_task(scene, lo: int, hi: int, method: str, combine: str, samples: int, device, constants,
                per_light: bool) -> dict:
    """Lights ``lo:hi`` of ``scene``: their fixed-point shading sum (``(n_cells, 3)`` int64) and,
    with ``per_light``, their hard shadings (``(hi - lo, n_cells, 3)`` float32)."""
    _worker_setup()
    import warp as wp

    from .blackboard import Blackboard
    from .kernels.shading import vec3l
    from .propagate import cast, exact_work, propagate_combined, shade

    start = time.perf_counter()
    dscene = _device_scene(scene, device, method)
    sub = dscene.light_subset(lo, hi)
    if per_light:
        board = Blackboard(sub.n_lights, sub.grid, sub.device)
        cast(sub, board, method, samples)
        fixed = wp.zeros(sub.n_cells, dtype=vec3l, device=sub.device)
        lights, _ = shade(sub, board, combine, constants=constants, fixed=fixed)
        lights = lights.numpy().reshape(sub.n_lights, sub.n_cells, 3)
        work = int(board.ray_count.sum()) if method == "bresenham" else exact_work(sub, None, samples)
        del board
    else:
        fixed, work = propagate_combined(sub, method, combine, samples, constants=constants,
                                         batch_bytes=TASK_BYTES)
        lights = None
    return {"fixed": fixed.numpy().reshape(sub.n_cells, 3), "per_light": lights, "work": int(work),
            "devices": {str(sub.device)}, "seconds": time.perf_counter() - start, "tasks": 1}


def _merge(a: dict, b: dict) -> dict:
    """Two batches' sums added (integers: exact, in any order)."""
    return {"fixed": a["fixed"] + b["fixed"], "per_light": None, "work": a["work"] + b["work"],
            "devices": a["devices"] | b["devices"], "seconds": a["seconds"] + b["seconds"],
            "tasks": a["tasks"] + b["tasks"]}


def _whole_task(scene, method, combine, samples, device, per_light):
    """A scene of one light (no sum to split): ``wm.propagate`` on the worker."""
    _worker_setup()
    from .propagate import propagate

    result = propagate(scene, method, combine, samples=samples, device=device, per_light=per_light)
    return {"shading": result.shading, "per_light": result.per_light, "work": int(result.stats["work"]),
            "devices": {result.stats["device"]}, "seconds": result.stats["seconds"], "tasks": 1}


# -- on the client ------------------------------------------------------------------------------


def propagate_on(client, scene, method=None, combine=None, *, samples=None, device=None, per_light: bool = True,
                 progress=None, batch_lights: int | None = None, max_gather_bytes: int | None = None):
    """``wm.propagate`` with the lights spread over the workers of a Dask cluster.

    Parameters
    ----------
    client : dask.distributed.Client
    scene, method, combine, samples, per_light, progress
        As for :func:`warp_mas.propagate`; ``progress(lights done, lights)`` as batches finish.
    device : str, optional
        The Warp device every worker uses; default: each worker's own default device.
    batch_lights : int, optional
        Lights per task (default: about two tasks per worker, each fitting ``TASK_BYTES``).
    max_gather_bytes : int, optional
        With ``per_light=True`` every light's shading comes back to this process; the run is
        refused before it starts if that needs more memory than this (default: half of the
        memory available now). ``per_light=False`` brings back one combined shading only.

    Returns
    -------
    Result
        As a local run: ``shading`` equal bit for bit to ``wm.propagate`` on the same kind of
        device, ``per_light`` (or None). ``blackboard`` is None: the blackboards stay on the
        workers. ``stats``: ``seconds``, ``work``, ``full``, ``device`` (the devices used),
        ``workers``, ``tasks``, ``task_seconds`` (summed over tasks), ``scatter_seconds``.
    """
    from .propagate import combine_constants, resolve_settings
    from .kernels.shading import FALLOFF_CODES
    from .result import Result

    check_client(client)
    method, combine, samples = resolve_settings(scene, method, combine, samples)
    if not isinstance(per_light, bool):
        raise TypeError(f"per_light must be True or False, got {per_light!r}")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable or None, got {progress!r}")
    n_lights, grid = len(scene.lights), tuple(scene.shape)
    n_cells = int(np.prod(grid))
    need = gather_bytes(n_lights, n_cells, per_light)
    cap = _available_bytes() // 2 if max_gather_bytes is None else max_gather_bytes
    if need > cap:
        raise ValueError(f"per_light={per_light} gathers {need / 2**30:.2f} GiB here ({n_lights} lights x "
                         f"{n_cells:,} cells), above max_gather_bytes={cap:,} ({cap / 2**30:.2f} GiB); use "
                         "per_light=False (only the combined shading comes back) or raise max_gather_bytes")
    n_workers = _n_workers(client)
    batches = light_batches(n_lights, n_workers, n_cells, batch_lights)
    start = time.perf_counter()
    scene_future = client.scatter(scene, broadcast=True, hash=False)
    scatter_seconds = time.perf_counter() - start
    run = uuid.uuid4().hex[:8]
    futures = []
    try:
        if n_lights == 1:
            futures = [client.submit(_whole_task, scene_future, method, combine, samples, device, per_light,
                                     key=f"warp-mas-light-0-{run}", pure=False)]
            out = futures[0].result()
            if progress is not None:
                progress(1, 1)
            shading, lights = out["shading"], out["per_light"]
        else:
            radiance = np.array([np.multiply(l.color, l.intensity) for l in scene.lights], np.float32)
            codes = [FALLOFF_CODES[l.falloff] for l in scene.lights]
            constants = combine_constants(radiance, codes, combine, n_lights)
            futures = [client.submit(_light_task, scene_future, lo, hi, method, combine, samples, device, constants,
                                     per_light, key=f"warp-mas-lights-{lo}-{hi}-{run}", pure=False)
                       for lo, hi in batches]
            out, lights = _reduce(client, futures, batches, per_light, n_lights, progress, run)
            fixed = out["fixed"]
            shading = (fixed.astype(np.float64) * constants[1]).astype(np.float32)  # = kernels.shading.from_fixed
        shading = shading.reshape(grid + (3,))
        if lights is not None:
            lights = lights.reshape((n_lights,) + grid + (3,))
    finally:
        # stop what still runs (an error or an interrupt here); finished results and the
        # scattered scene are released with their last reference
        unfinished = [f for f in futures if not f.done()]
        if unfinished:
            client.cancel(unfinished)
        del futures, scene_future
    stats = {"seconds": time.perf_counter() - start, "work": out["work"], "full": True,
             "device": ", ".join(sorted(out["devices"])), "workers": n_workers, "tasks": len(batches),
             "task_seconds": out["seconds"], "scatter_seconds": scatter_seconds}
    return Result(shading=shading, per_light=lights, blackboard=None, method=method, combine=combine,
                  lights=list(scene.lights), voxel_size=scene.voxel_size, origin=tuple(scene.origin),
                  name=scene.name, samples=samples, stats=stats)


def _reduce(client, futures, batches, per_light: bool, n_lights: int, progress, run: str):
    """Add the batches' sums pairwise on the workers as they finish (one array comes back);
    with ``per_light`` the batches come back as they finish and are added here instead."""
    from distributed import as_completed

    sizes = {f.key: hi - lo for f, (lo, hi) in zip(futures, batches)}
    lights = None
    done = 0
    if per_light:
        lo_of = {f.key: lo for f, (lo, hi) in zip(futures, batches)}
        total = None
        for future, out in as_completed(futures, with_results=True):
            if lights is None:
                lights = np.empty((n_lights,) + out["per_light"].shape[1:], np.float32)
            lo = lo_of[future.key]
            lights[lo: lo + sizes[future.key]] = out["per_light"]
            out["per_light"] = None
            total = out if total is None else _merge(total, out)
            done += sizes[future.key]
            if progress is not None:
                progress(done, n_lights)
        return total, lights
    pending = as_completed(futures)
    ready = []
    merges = 0
    for future in pending:
        if future.status == "error":
            future.result()  # raises the task's error here
        if future.key in sizes:
            done += sizes[future.key]
            if progress is not None:
                progress(done, n_lights)
        ready.append(future)
        if len(ready) == 2:
            merges += 1
            merged = client.submit(_merge, *ready, key=f"warp-mas-sum-{merges}-{run}", pure=False)
            pending.add(merged)
            # hold the sum, not its parts: their results may go from the workers' memory once it
            # is computed (the scheduler still knows how to recompute them if it is lost)
            futures.append(merged)
            for part in ready:
                futures.remove(part)
            ready = []
    (last,) = ready
    return last.result(), None
