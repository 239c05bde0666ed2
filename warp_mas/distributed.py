"""Lights and animation frames on a Dask cluster (``dask.distributed``).

Two kinds of work split cleanly over the workers of a cluster:

* **lights** -- each light's hard shading is independent of the others', and their combined
  shading is a sum. :func:`propagate_on` puts the scene on the cluster once
  (:func:`share_scene`), sends the lights out in contiguous batches, and adds the batches'
  combined shadings in a tree of reduction tasks on the workers. The sums are the fixed-point
  integers of ``warp_mas.kernels.shading`` (one scale for all the scene's lights), so any
  grouping of the lights and any order of the additions gives the shading of a local
  ``wm.propagate`` bit for bit;
* **frames** -- an animation splits into contiguous ranges of frames. :func:`animate_on` gives
  each range to one task: an incremental :class:`~warp_mas.incremental.Propagator` that starts
  with a full propagation of the range's first frame.

Each task runs on its worker's own Warp device: ``device=None`` lets every worker take Warp's
default (its GPU where it has one -- ``dask-cuda`` gives each worker one -- else its CPU).
A task sets ``WARP_MAS_THREADS=1`` unless the worker's environment sets it: one Dask thread, one
CPU thread, so that ``n_workers * threads_per_worker`` tasks share the cores without
oversubscribing them.

Faults: the tasks are pure (their result depends on their arguments only; an animation task
returns its frames and writes no file: the client writes every file, through one output
transaction), so when a worker dies the scheduler runs its tasks again elsewhere and each
batch of lights still enters the reduction exactly once. The scene is a task's result too, so a
lost copy of it is computed again (:func:`share_scene`).

``dask.distributed`` is an optional dependency (``pip install "warp-mas[distributed]"``),
imported only by these functions.
"""

from __future__ import annotations

import math
import os
import time
import uuid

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


def light_batches(n_lights: int, n_workers: int, n_cells: int, batch_lights: int | None = None, *,
                  per_light: bool = False, task_bytes: int = TASK_BYTES) -> list[tuple[int, int]]:
    """Contiguous ``(lo, hi)`` ranges of lights, one per task.

    ``batch_lights`` lights per task if given; else about ``BATCHES_PER_WORKER`` tasks per
    worker (each task's result is one fixed-point sum, 24 bytes per cell, whatever its number
    of lights: fewer tasks move less data through the reduction). With ``per_light`` a task
    holds its lights' blackboards and shadings at once (44 bytes per light and cell), so the
    default batch is also kept to what fits ``task_bytes``; without it a task propagates its
    lights in sub-batches that fit ``task_bytes`` (``warp_mas.propagate.propagate_combined``)."""
    if batch_lights is None:
        batch_lights = math.ceil(n_lights / (BATCHES_PER_WORKER * max(1, n_workers)))
        if per_light:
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
#: Tasks of one run share it (the scene object is the shared key's value, the same for every task
#: on that worker), so the grids are uploaded once per worker, not once per task.
_CACHE: dict = {}


def _scene_task(scene):
    """The scene itself: as a task's result it is a key the scheduler can compute again."""
    return scene


def _worker_setup():
    os.environ.setdefault("WARP_MAS_THREADS", "1")
    from .quiet import quiet_warp

    quiet_warp()


def _release_caches():
    """Drop this worker's cached device scene and propagators (after a run: they hold device
    memory, and the scene object the scheduler has let go)."""
    _CACHE.clear()
    _PROPAGATORS.clear()


def _release_on_workers(client):
    try:
        client.run(_release_caches, on_error="ignore")
    except Exception:  # a worker going away meanwhile must not fail a finished run
        pass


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
        _ = dscene.absorption, dscene.all_rays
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

    start, cpu = time.perf_counter(), time.thread_time()
    dscene = _device_scene(scene, device, method)
    sub = dscene.light_subset(lo, hi)
    if per_light:
        board = Blackboard(sub.n_lights, sub.grid, sub.device, floating=method == "exact")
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
            "devices": {str(sub.device)}, "seconds": time.perf_counter() - start,
            "cpu_seconds": time.thread_time() - cpu, "tasks": 1}


def _merge(a: dict, b: dict) -> dict:
    """Two batches' sums added (integers: exact, in any order)."""
    return {"fixed": a["fixed"] + b["fixed"], "per_light": None, "work": a["work"] + b["work"],
            "devices": a["devices"] | b["devices"], "seconds": a["seconds"] + b["seconds"],
            "cpu_seconds": a["cpu_seconds"] + b["cpu_seconds"], "tasks": a["tasks"] + b["tasks"]}


def _whole_task(scene, method, combine, samples, device, per_light):
    """A scene of one light (no sum to split): ``wm.propagate`` on the worker."""
    _worker_setup()
    from .propagate import propagate

    result = propagate(scene, method, combine, samples=samples, device=device, per_light=per_light)
    return {"shading": result.shading, "per_light": result.per_light, "work": int(result.stats["work"]),
            "devices": {result.stats["device"]}, "seconds": result.stats["seconds"], "cpu_seconds": None, "tasks": 1}


# -- on the client ------------------------------------------------------------------------------


def share_scene(client, scene, run: str):
    """``scene`` on the cluster as one key that every task of run ``run`` takes, and that
    survives the loss of any worker.

    Not ``client.scatter``: a scattered key lost with the last worker holding it is gone for
    good, and Dask's active memory manager (on by default) drops the extra copies of a key that
    no task is waiting for, so even a broadcast scatter can end up on one worker. A key that a
    task computed is computed again elsewhere (the scheduler keeps the task, with the pickled
    scene in it). Workers fetch it from one another when their first task needs it. Returns the
    future and the seconds until one worker held it."""
    import warnings

    from distributed import wait

    start = time.perf_counter()
    with warnings.catch_warnings():  # the scene is in the graph once, on purpose
        warnings.filterwarnings("ignore", message="Sending large graph")
        future = client.submit(_scene_task, scene, key=f"warp-mas-scene-{run}", pure=False)
    wait([future])
    return future, time.perf_counter() - start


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
        Lights per task (default: about two tasks per worker; with ``per_light`` no more than
        fit ``TASK_BYTES``; see :func:`light_batches`).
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
        ``workers``, ``tasks``, ``task_seconds`` (wall time, summed over tasks),
        ``task_cpu_seconds`` (the tasks' own CPU time: below ``task_seconds`` when the workers'
        threads wait for a core or a GPU; None for a one-light scene), ``share_seconds``.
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
    if max_gather_bytes is not None and (isinstance(max_gather_bytes, bool) or not isinstance(max_gather_bytes, int)):
        raise TypeError(f"max_gather_bytes must be an int or None, got {max_gather_bytes!r}")
    need = gather_bytes(n_lights, n_cells, per_light)
    cap = _available_bytes() // 2 if max_gather_bytes is None else max_gather_bytes
    if need > cap:
        advice = ("use per_light=False (only the combined shading comes back) or raise max_gather_bytes"
                  if per_light else "raise max_gather_bytes")
        raise ValueError(f"per_light={per_light} gathers {need / 2**30:.2f} GiB here ({n_lights} lights x "
                         f"{n_cells:,} cells), above max_gather_bytes={cap:,} ({cap / 2**30:.2f} GiB); {advice}")
    n_workers = _n_workers(client)
    batches = light_batches(n_lights, n_workers, n_cells, batch_lights, per_light=per_light)
    start = time.perf_counter()
    run = uuid.uuid4().hex[:8]
    scene_future, share_seconds = share_scene(client, scene, run)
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
        # shared scene are released with their last reference
        unfinished = [f for f in futures if not f.done()]
        if unfinished:
            client.cancel(unfinished)
        del futures, scene_future
        _release_on_workers(client)
    stats = {"seconds": time.perf_counter() - start, "work": out["work"], "full": True,
             "device": ", ".join(sorted(out["devices"])), "workers": n_workers, "tasks": len(batches),
             "task_seconds": out["seconds"], "task_cpu_seconds": out["cpu_seconds"], "share_seconds": share_seconds}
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


# -- animation ----------------------------------------------------------------------------------

#: The most frame data (shadings, per-light shadings, preview images) one animation task sends
#: back at once; a chunk of frames is sent out as pieces that fit.
PIECE_BYTES = 256 << 20

#: The incremental propagators of the chunks a worker is running: ``(run, chunk) -> dict``
#: with ``prop``, ``next`` (the position in the frame list the next piece must start at) and
#: ``full_work``. Only a cache: a piece that finds no propagator for its position (its worker
#: died, or the scheduler moved it) starts a new one with a full propagation of its first frame,
#: which gives the same frames.
_PROPAGATORS: dict = {}


def frame_chunks(n_frames: int, n_workers: int, chunk_frames: int | None = None) -> list[tuple[int, int]]:
    """Contiguous ``(lo, hi)`` ranges of positions in the frame list: ``chunk_frames`` frames
    each, or (default) one range per worker, as even as possible. Each starts with a full
    propagation, so fewer, longer chunks do less work."""
    if chunk_frames is None:
        bounds = np.linspace(0, n_frames, min(n_frames, max(1, n_workers)) + 1).round().astype(int)
        return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    if isinstance(chunk_frames, bool) or not isinstance(chunk_frames, int) or chunk_frames < 1:
        raise ValueError(f"chunk_frames must be an int >= 1, got {chunk_frames!r}")
    return [(lo, min(lo + chunk_frames, n_frames)) for lo in range(0, n_frames, chunk_frames)]


def _frames_task(scene, run: str, chunk: int, frames: list[int], lo: int, last: bool, settings: dict) -> dict:
    """Frames ``frames`` (positions ``lo, lo + 1, ...`` of chunk ``chunk``): their records,
    shadings (and per-light shadings when EXR files are written) and preview images."""
    _worker_setup()
    from distributed import get_worker

    from .animate import frame_record, frame_step, preview_camera
    from .incremental import Propagator

    for key in [k for k in _PROPAGATORS if k[0] != run]:
        del _PROPAGATORS[key]  # an earlier run's
    entry = _PROPAGATORS.pop((run, chunk), None)
    if entry is None or entry["next"] != lo:
        prop = Propagator(scene, settings["method"], settings["combine"], samples=settings["samples"],
                          device=settings["device"], memory_cap_bytes=settings["memory_cap_bytes"])
        entry = {"prop": prop, "full_work": None}
    camera = preview_camera(scene, settings["preview"], settings["view"])
    out = []
    for frame in frames:
        start = time.perf_counter()
        result, image, _ = frame_step(entry["prop"], scene, frame, camera=camera, preview=settings["preview"],
                                      slice_axis=settings["slice_axis"], look=settings["look"],
                                      objects=settings["objects"], device=settings["device"])
        if result.stats["full"]:
            entry["full_work"] = result.stats["work"]
        out.append({"record": frame_record(frame, result.stats, entry["full_work"], start, None),
                    "shading": np.array(result.shading),  # copies: the propagator reuses its buffers
                    "per_light": np.array(result.per_light) if settings["write_exr"] else None,
                    "image": image})
    if not last:
        entry["next"] = lo + len(frames)
        _PROPAGATORS[(run, chunk)] = entry
    try:
        worker = get_worker().address
    except ValueError:  # not on a worker (called directly)
        worker = None
    return {"frames": out, "worker": worker}


def _look_task(scene, frame: int, settings: dict) -> dict:
    """The preview look of a run whose exposure is ``"auto"``: measured on a full propagation
    of its first frame, as a local run measures it, so that every chunk shares it."""
    _worker_setup()
    from .animate import frame_step, preview_camera
    from .incremental import Propagator

    prop = Propagator(scene, settings["method"], settings["combine"], samples=settings["samples"],
                      device=settings["device"], memory_cap_bytes=settings["memory_cap_bytes"])
    camera = preview_camera(scene, settings["preview"], settings["view"])
    _, _, look = frame_step(prop, scene, frame, camera=camera, preview=settings["preview"],
                            slice_axis=settings["slice_axis"], look=settings["look"], objects=settings["objects"],
                            device=settings["device"])
    return look


def animate_on(client, scene, outdir, *, method=None, combine=None, samples=None, device=None, frames=None,
               write_exr: bool = True, preview="gif", progress=None, memory_cap_bytes=None, exposure="auto",
               fps: float = 12.0, slice_axis: int = 0, view: str = "camera", curve: str = "clamp", gamma=2.2,
               objects: bool = True, inputs=(), chunk_frames: int | None = None,
               piece_bytes: int | None = None) -> list[dict]:
    """``wm.animate`` with the frames spread over the workers of a Dask cluster.

    The frame list is cut into contiguous chunks (``chunk_frames`` frames each; default one
    chunk per worker). Each chunk is one incremental ``Propagator`` on a worker, starting with
    a full propagation of its first frame; its frames come back in pieces of at most
    ``piece_bytes`` (default ``PIECE_BYTES``), each piece asked of the worker that holds the
    chunk's propagator. The frames equal those of a local run (an incremental frame equals
    its full propagation).

    **Who writes:** this process, the client, writes every file (EXR, PNG, GIF) as the pieces
    arrive, through the same atomic writers as a local run; the workers write nothing, so no
    shared filesystem is needed. Every output is reserved before the first task is sent and
    renamed into place only after the last frame (``warp_mas.io.outputs``): if the run fails or
    is interrupted, only its temporary files (and the folders it created) are removed, and files
    from earlier runs stay as they were, as locally. The client fetches one
    piece at a time, as it writes it; a worker holds at most two pieces of a chunk.

    An ``"auto"`` preview exposure is measured first, by one task that propagates the first
    frame in full, so that every chunk's previews share the exposure a local run would use.

    Other parameters as for :func:`warp_mas.animate`; returns its records, in frame-list order.
    """
    from .animate import _check_gif_memory, _paths, _stem, check_arguments, format_frame, preview_camera, \
        reserve_outputs, write_frame
    from .io.outputs import Outputs, input_paths
    from .incremental import _check_cap
    from .propagate import resolve_settings
    from .result import Result

    check_client(client)
    scene, source, outdir, preview, progress, chosen = check_arguments(
        scene, outdir, frames=frames, write_exr=write_exr, preview=preview, progress=progress, view=view,
        slice_axis=slice_axis, fps=fps, exposure=exposure, curve=curve, gamma=gamma)
    method, combine, samples = resolve_settings(scene, method, combine, samples)
    _check_cap(memory_cap_bytes)
    stem = _stem(scene, source)
    if preview == "gif":
        from .io.preview import write_gif
    n_workers = _n_workers(client)
    chunks = frame_chunks(len(chosen), n_workers, chunk_frames)
    n_cells = int(np.prod(scene.shape))
    frame_bytes = n_cells * 12 * (1 + (len(scene.lights) if write_exr else 0)) + (3 << 18 if preview else 0)
    piece_bytes = PIECE_BYTES if piece_bytes is None else piece_bytes
    if isinstance(piece_bytes, bool) or not isinstance(piece_bytes, int) or piece_bytes < 1:
        raise ValueError(f"piece_bytes must be an int >= 1, got {piece_bytes!r}")
    per_piece = max(1, piece_bytes // frame_bytes)
    settings = {"method": method, "combine": combine, "samples": samples, "device": device,
                "memory_cap_bytes": memory_cap_bytes, "preview": preview, "view": view, "slice_axis": slice_axis,
                "look": {"exposure": exposure, "curve": curve, "gamma": gamma}, "objects": objects,
                "write_exr": write_exr}
    run = uuid.uuid4().hex[:8]

    if preview == "gif":
        _check_gif_memory(scene, len(chosen), preview_camera(scene, preview, view), slice_axis)
    outputs = Outputs(outdir, inputs=input_paths(scene, source) + _paths(inputs))
    records: list = [None] * len(chosen)
    images: list = [None] * len(chosen)
    futures = []
    reported = 0
    scene_future = None
    try:
        from distributed import as_completed

        temps = reserve_outputs(outputs, stem, chosen, write_exr=write_exr, preview=preview)
        scene_future, _ = share_scene(client, scene, run)
        if preview is not None and settings["look"]["exposure"] == "auto":
            # one exposure for every frame, measured on the first, as locally
            settings["look"] = client.submit(_look_task, scene_future, chosen[0], settings, pure=False,
                                             key=f"warp-mas-look-{run}").result()

        def piece(chunk: int, lo: int, worker=None):
            hi = min(lo + per_piece, chunks[chunk][1])
            future = client.submit(_frames_task, scene_future, run, chunk, chosen[lo:hi], lo, hi == chunks[chunk][1],
                                   settings, key=f"warp-mas-frames-{chunk}-{lo}-{run}", pure=False,
                                   **({} if worker is None else {"workers": [worker], "allow_other_workers": True}))
            futures.append(future)
            return future, (chunk, lo, hi)

        where = {}
        first = []
        for c, (lo, _) in enumerate(chunks):
            future, span = piece(c, lo)
            where[future.key] = span
            first.append(future)
        pending = as_completed(first)
        for future in pending:
            # fetched only now, one piece at a time: the others wait in their workers' memory
            # (each chunk has at most two pieces out), not in this process's
            out = future.result()
            chunk, lo, hi = where.pop(future.key)
            futures.remove(future)
            if hi < chunks[chunk][1]:  # the chunk's next piece, from the worker holding its propagator
                nxt, span = piece(chunk, hi, out["worker"])
                where[nxt.key] = span
                pending.add(nxt)
            for pos, item in zip(range(lo, hi), out["frames"]):
                start = time.perf_counter()
                record = item["record"]
                result = Result(shading=item["shading"], per_light=item["per_light"], blackboard=None, method=method,
                                combine=combine, lights=list(scene.lights), voxel_size=scene.voxel_size,
                                origin=tuple(scene.origin), name=scene.name, samples=samples)
                exr = write_frame(outputs, temps, record["frame"], result, item["image"])
                record["exr"] = None if exr is None else str(exr)
                record["seconds_total"] += time.perf_counter() - start
                records[pos] = record
                if preview == "gif":
                    images[pos] = item["image"]
            del out
            while reported < len(records) and records[reported] is not None:  # in frame-list order
                if progress is not None:
                    progress(format_frame(records[reported]))
                reported += 1
        if temps["gif"] is not None:
            write_gif(temps["gif"], images, fps=fps)
        outputs.commit()
    except BaseException:
        unfinished = [f for f in futures if not f.done()]
        if unfinished:
            client.cancel(unfinished)
        outputs.rollback()
        raise
    finally:
        del futures, scene_future
        _release_on_workers(client)
    return records
