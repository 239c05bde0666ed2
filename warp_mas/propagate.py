"""Step 2 of the paper, light propagation, and the ``propagate`` entry point.

``propagate`` validates, allocates the blackboard, launches the ray kernels, then the shading
reduction (``warp_mas.kernels.shading``), and returns NumPy arrays. The launch helpers below are
shared with the incremental ``Propagator`` and the gradient code.
"""

from __future__ import annotations

import functools
import math
import time
from numbers import Integral

import numpy as np
import warp as wp

from . import host_buffers
from .blackboard import Blackboard
from .deposit import deposit_launch
from .device_scene import DeviceScene
from .limits import check_record_limits, check_shading_range
from .kernels import exact as ke
from .kernels import shading as ks
from .kernel_cache import load_kernels, modules_for
from .kernels.records import vec4d
from .result import Result
from .scene import Scene
from .orthants import NO_SPLIT, cast_in_groups
from .threads import check_threads, enough_lights, parallel_launch, threads_for

METHODS = ("bresenham", "exact")
COMBINES = ("mean", "sum")


def resolve_settings(scene: Scene, method=None, combine=None, samples=None) -> tuple[str, str, int]:
    """Fill unset arguments from the scene's ``[render]`` table, then validate all three."""
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a warp_mas.Scene, got {type(scene).__name__}")
    method = scene.render.get("method", "bresenham") if method is None else method
    combine = scene.render.get("combine", "mean") if combine is None else combine
    samples = scene.render.get("samples", 1) if samples is None else samples
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if combine not in COMBINES:
        raise ValueError(f"combine must be one of {COMBINES}, got {combine!r}")
    if isinstance(samples, bool) or not isinstance(samples, Integral):
        raise TypeError(f"samples must be an int, got {samples!r}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples!r}")
    if method == "bresenham" and samples != 1:
        raise ValueError(f"samples applies to method='exact' only; got samples={samples!r} with method='bresenham'")
    check_record_limits(scene.shape, method, int(samples))
    check_shading_range(scene.lights, combine)
    return method, combine, int(samples)


def cast_bresenham(dscene: DeviceScene, blackboard: Blackboard, ray_ids: wp.array, sign: int = 1, *,
                   absorption: wp.array | None = None, record_tape: bool = True):
    """Cast the rays ``ray_ids`` of every light and add (``sign=1``) or remove (-1) their data
    (through ``absorption``, ``(n_cells,)`` vec3, default the scene's).

    On CPU threads: by light when there are enough lights (each thread writes its own lights'
    records), else by the orthant of the rays' ends around each light
    (``warp_mas.orthants``); either way no two threads write the same record. A thread more
    only for each ``GRAIN["ray_steps"]`` steps the rays may take (``threads_for``)."""
    if ray_ids.shape[0] == 0:
        return
    absorption = dscene.absorption if absorption is None else absorption
    bound = dscene.n_lights * ray_ids.shape[0] * max(dscene.shape3)  # steps, at most
    threads = threads_for(bound, "ray_steps", dscene.threads) if dscene.device.is_cpu else 1
    if threads > 1 and not enough_lights(dscene.n_lights, threads):
        cast_in_groups(absorption, dscene.shape3, dscene.light_cells, dscene.light_cells_np, dscene.ray_ends,
                       dscene.ray_ends_np, ray_ids, sign, blackboard.records, dscene.ray_steps, threads,
                       grid=dscene.grid if ray_ids is getattr(dscene, "_all_rays", None) else None)
        return
    kernel, dim, inputs, outputs, sliced = deposit_launch(
        absorption, dscene.shape_vec, dscene.light_cells, dscene.ray_ends, ray_ids, sign, NO_SPLIT,
        blackboard.records, blackboard.records, dscene.ray_steps)
    parallel_launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=dscene.device, threads=threads,
                    record_tape=record_tape, split_axis=0, sliced=sliced)


def cast_exact(dscene: DeviceScene, blackboard: Blackboard, cell_ids: wp.array, samples: int):
    """Compute (overwrite) the blackboard entries of the cells ``cell_ids`` for every light
    (``blackboard`` must hold float64 records: ``Blackboard(..., floating=True)``)."""
    if blackboard.records.dtype != vec4d:
        raise TypeError("cast_exact writes float64 records: the blackboard must be Blackboard(..., floating=True)")
    if cell_ids.shape[0] == 0:
        return
    parallel_launch(  # a gather: CPU threads take slices of the cells
        ke.exact_gather,
        dim=(dscene.n_lights, cell_ids.shape[0]),
        inputs=[dscene.extinction, dscene.shape_vec, dscene.light_positions, dscene.box_lo, dscene.box_hi,
                dscene.bricks, cell_ids,
                int(samples), dscene.jitter],
        outputs=[blackboard.records],
        device=dscene.device,
        threads=threads_for(dscene.n_lights * cell_ids.shape[0], "segments", dscene.threads),
        split_axis=1,
        sliced={"cell_ids": 0},
    )


def combine_constants(radiance: np.ndarray, falloff_codes, combine: str, n_lights: int) -> tuple[float, float]:
    """``(scale, factor)`` of the fixed-point combination (``warp_mas.kernels.shading``) of the
    lights with these ``radiance`` (``(n, 3)``) and falloff codes: ``scale`` the largest power of
    two for which the brightest possible sum stays below ``2**61``, ``factor`` the combine weight
    (``1 / n_lights`` for ``"mean"``) over ``scale``. Chosen from all of a scene's lights, so
    that every batch of them, on any device or worker, sums in the same units.

    A scene of one light has no sum to reorder: ``(0.0, 1.0)``, and its shading is exactly its
    one light's (the two can share a buffer)."""
    if n_lights == 1:
        return 0.0, 1.0
    radiance = np.asarray(radiance, dtype=np.float64).reshape(-1, 3)
    peak = np.array([ks.FALLOFF_MAX[int(code)] for code in np.asarray(falloff_codes).ravel()], np.float64)
    bound = float((np.maximum(radiance.max(axis=1, initial=0.0), 0.0) * peak).sum()) if len(peak) else 0.0
    exponent = math.frexp(bound)[1] if bound > 0 else 0  # bound < 2**exponent
    scale = math.ldexp(1.0, 61 - exponent)
    weight = 1.0 / n_lights if combine == "mean" else 1.0
    return scale, weight / scale


def scene_constants(dscene: DeviceScene, combine: str) -> tuple[float, float]:
    """``combine_constants`` of all the lights of ``dscene``."""
    return combine_constants(dscene.radiance_np, dscene.light_falloff.numpy(), combine, dscene.n_lights)


def _nothing(dtype, device, columns: int | None = None) -> wp.array:
    """A zero-length array (``(0, columns)`` with ``columns``), one per dtype, shape and device:
    no kernel can write it, so every launch shares it."""
    return _zero_length(dtype, wp.get_device(device).alias, columns)


@functools.lru_cache(maxsize=64)
def _zero_length(dtype, device: str, columns: int | None) -> wp.array:
    return wp.empty(0 if columns is None else (0, columns), dtype=dtype, device=device)


def _no_fixed(device) -> wp.array:
    """A zero-length fixed-point array: "write the shading, do not accumulate" (``shade_cell``)."""
    return _nothing(ks.vec3l, device)


def launch_shade(dscene: DeviceScene, blackboard: Blackboard, radiance: wp.array, constants: tuple[float, float],
                 per_light: wp.array, shading: wp.array | None, record_tape: bool = True, fixed: wp.array | None = None,
                 window: tuple | None = None):
    """Launch the shading reduction: a row of cells per Warp thread on the CPU (CPU threads
    take slices of the rows, a thread for each ``GRAIN["cells"]`` light-cells), a cell on a GPU.

    ``constants`` is ``(scale, factor)`` (``combine_constants``). With ``fixed`` the lights'
    fixed-point sum is added to it instead of writing ``shading``. ``window``: ``(lo, hi)``
    3D cell corners (``hi`` exclusive) of the box to shade, default the whole grid."""
    lo, hi = ((0, 0, 0), dscene.shape3) if window is None else window
    nz, ny, nx = (int(h) - int(l) for l, h in zip(lo, hi))
    if nz * ny * nx <= 0:
        return
    span = ks.row_span(dscene.device, nx)
    scale, factor = constants
    if shading is None:
        shading = _nothing(wp.vec3, dscene.device)
    elif per_light.shape[0] == 1 and per_light.ptr == shading.ptr:
        # one light whose hard shading is the combined shading (``shade``): one store per cell
        per_light = _nothing(wp.vec3, dscene.device, dscene.n_cells)
    parallel_launch(
        ks.shade_kernel(blackboard.records.dtype),
        dim=(nz * ny, (nx + span - 1) // span),
        inputs=[blackboard.records, dscene.shape_vec, wp.vec3i(*lo), wp.vec3i(nz, ny, nx), dscene.light_positions64,
                radiance, dscene.light_falloff, wp.float64(scale), wp.float64(factor), span, 0],
        outputs=[per_light, shading, _no_fixed(dscene.device) if fixed is None else fixed],
        device=dscene.device,
        record_tape=record_tape,
        threads=threads_for(dscene.n_lights * nz * ny * nx, "cells", dscene.threads),
        balance=1,  # rows of equal cost
        offset="row0",
    )


def empty_vec3(shape, device) -> wp.array:
    """An uninitialised ``wp.vec3`` array; on the CPU a host array reused from an earlier call
    where one is free (``warp_mas.host_buffers``: no page faults on every call)."""
    if device.is_cpu:
        host = host_buffers.take(tuple(shape) + (3,), np.float32, zero=False)
        return wp.array(host, dtype=wp.vec3, device=device, copy=False)
    return wp.empty(shape, dtype=wp.vec3, device=device)


def shade(dscene: DeviceScene, blackboard: Blackboard, combine: str, per_light=None, shading=None, *,
          constants: tuple[float, float] | None = None, fixed: wp.array | None = None):
    """Reduce the blackboard to ``(per_light, shading)`` device arrays (allocated if not given).

    ``constants``: ``(scale, factor)`` when ``dscene`` holds only a batch of a scene's lights
    (``combine_constants`` of all of them; default: of ``dscene``'s own). With ``fixed`` the
    batch's fixed-point sum is added to it and ``shading`` is neither allocated nor written.
    """
    constants = scene_constants(dscene, combine) if constants is None else constants
    if fixed is None and per_light is None and shading is None and dscene.n_lights == 1 and constants == (0.0, 1.0):
        # one light: its hard shading is the combined shading, so both are one array (the
        # kernel writes the same value through both names)
        shading = empty_vec3((dscene.n_cells,), dscene.device)
        per_light = shading.reshape((1, dscene.n_cells))
    if per_light is None:
        per_light = empty_vec3((dscene.n_lights, dscene.n_cells), dscene.device)
    if shading is None and fixed is None:
        shading = empty_vec3((dscene.n_cells,), dscene.device)
    launch_shade(dscene, blackboard, dscene.light_radiance, constants, per_light, shading, fixed=fixed)
    return per_light, shading


def finish_fixed(fixed: wp.array, factor: float) -> wp.array:
    """The float32 shading of fixed-point totals (``ks.finish_fixed``), on their device."""
    shading = wp.empty(fixed.shape[0], dtype=wp.vec3, device=fixed.device)
    wp.launch(ks.finish_fixed, dim=fixed.shape[0], inputs=[fixed, wp.float64(factor)], outputs=[shading],
              device=fixed.device)
    return shading


def bresenham_work(dscene: DeviceScene) -> int:
    """Cells written by the last cast of every ray of ``dscene`` (its ``ray_steps``)."""
    return int(dscene.ray_steps.numpy().sum(dtype=np.int64))


def exact_work(dscene: DeviceScene, cell_ids: np.ndarray | None, samples: int) -> int:
    """Cells crossed by all exact-mode segments (one per light, cell and sample): the L1
    distance from the light's cell to each cell, plus one. For the whole grid the sum separates
    by axis, so it costs O(nz + ny + nx) per light."""
    shape3 = np.array(dscene.shape3)
    work = 0
    if cell_ids is None:
        n_cells = int(np.prod(shape3))
        for lc in dscene.light_cells_np:
            for axis in range(3):
                steps = np.abs(np.arange(shape3[axis]) - lc[axis]).sum()
                work += int(steps) * (n_cells // int(shape3[axis]))
            work += n_cells
        return work * int(samples)
    idx = np.stack(np.unravel_index(np.asarray(cell_ids), dscene.shape3), axis=1)
    for lc in dscene.light_cells_np:
        work += int(np.abs(idx - np.clip(lc, 0, shape3 - 1)).sum()) + len(idx)
    return work * int(samples)


def make_result(dscene: DeviceScene, blackboard: Blackboard, per_light, shading, *, scene: Scene, method: str,
                combine: str, samples: int, stats: dict) -> Result:
    """Copy device outputs to NumPy and wrap them with their settings."""
    grid = dscene.grid
    result = Result(
        shading=shading.numpy().reshape(grid + (3,)),
        per_light=per_light.numpy().reshape((dscene.n_lights,) + grid + (3,)),
        blackboard=blackboard,
        method=method,
        combine=combine,
        lights=list(scene.lights),
        voxel_size=scene.voxel_size,
        origin=tuple(scene.origin),
        name=scene.name,
        samples=samples,
        stats=stats,
    )
    result.device_shading = shading
    result.device_per_light = per_light
    return result


def launch_in_chunks(cast, ids: wp.array, progress, chunks: int = 20):
    """Run ``cast(ids)`` at once, or in slices reporting ``progress(done, total)`` after each."""
    total = ids.shape[0]
    if progress is None or total == 0:
        cast(ids)
        return
    bounds = np.linspace(0, total, min(chunks, total) + 1).astype(int)
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        cast(ids[int(lo):int(hi)])
        wp.synchronize_device(ids.device)
        progress(int(hi), total)


#: Device memory for the blackboard and per-light buffers when ``per_light=False``: lights are
#: then propagated in batches that fit, and only the combined shading is kept.
BATCH_BYTES = 1 << 30


def new_blackboard(dscene: DeviceScene, method: str, n_lights: int | None = None) -> Blackboard:
    """The blackboard that ``cast`` fills for ``n_lights`` (default all) of ``dscene``'s lights:
    zeroed (on the scene's CPU threads) for Bresenham's scatter; left uninitialised for exact
    mode, whose gather writes every record."""
    n_lights = dscene.n_lights if n_lights is None else n_lights
    exact = method == "exact"
    return Blackboard(n_lights, dscene.grid, dscene.device, floating=exact, zeroed=not exact,
                      threads=dscene.threads if dscene.device.is_cpu else 1)


def cast(dscene: DeviceScene, blackboard: Blackboard, method: str, samples: int, progress=None):
    """Cast every ray (Bresenham) or compute every cell (exact) of ``dscene``'s lights."""
    if method == "bresenham":
        launch_in_chunks(lambda ids: cast_bresenham(dscene, blackboard, ids), dscene.all_rays, progress)
    else:
        launch_in_chunks(lambda ids: cast_exact(dscene, blackboard, ids, samples), dscene.all_cells, progress)


def propagate_combined(dscene: DeviceScene, method: str, combine: str, samples: int, progress=None,
                       batch_bytes: int | None = None, *, constants: tuple[float, float] | None = None,
                       n_done: int = 0, n_total: int | None = None):
    """The combined shading only, lights propagated in batches whose blackboard fits
    ``batch_bytes``. Returns ``(fixed, work)``: the lights' fixed-point sum (``(n_cells,)``
    ``vec3l``; ``finish_fixed`` makes it a shading) and the cells visited.

    ``constants`` (default: of ``dscene``'s lights) when ``dscene`` is a batch of a larger
    scene; ``progress(n_done + lights done, n_total)`` after each batch."""
    batch_bytes = BATCH_BYTES if batch_bytes is None else batch_bytes
    constants = scene_constants(dscene, combine) if constants is None else constants
    n_total = dscene.n_lights if n_total is None else n_total
    per_cell = 4 * 8 + 3 * 4  # blackboard record and per-light value
    batch = int(max(1, min(dscene.n_lights, batch_bytes // max(1, dscene.n_cells * per_cell))))
    _ = dscene.absorption if method == "bresenham" else (dscene.extinction, dscene.bricks)  # shared by batches
    fixed = wp.zeros(dscene.n_cells, dtype=ks.vec3l, device=dscene.device)
    per_light = wp.empty((batch, dscene.n_cells), dtype=wp.vec3, device=dscene.device)
    blackboard = new_blackboard(dscene, method, batch)
    work = 0
    for lo in range(0, dscene.n_lights, batch):
        sub = dscene.light_subset(lo, min(lo + batch, dscene.n_lights))
        if sub.n_lights != blackboard.n_lights:
            blackboard = new_blackboard(dscene, method, sub.n_lights)
            per_light = per_light[: sub.n_lights]
        elif method == "bresenham":  # exact mode overwrites every record
            blackboard.zero()
        cast(sub, blackboard, method, samples)
        shade(sub, blackboard, combine, per_light, constants=constants, fixed=fixed)
        work += bresenham_work(sub) if method == "bresenham" else exact_work(sub, None, samples)
        if progress is not None:
            wp.synchronize_device(dscene.device)
            progress(n_done + min(lo + batch, dscene.n_lights), n_total)
    return fixed, work


def check_memory(scene: Scene, per_light: bool, device=None, caller: str = "propagate") -> int:
    """Refuse, before allocating, a propagation estimated not to fit in the memory available
    (``warp_mas.memory``); returns the estimate in bytes. ``caller`` names what asks, in the
    message: ``"propagate"`` (whose way out may be ``per_light=False``) or another name."""
    from .memory import device_is_cpu, propagation_bytes, require

    n_cells, n_lights = int(np.prod(scene.shape)), len(scene.lights)
    grid = "x".join(map(str, scene.shape))
    if not per_light:
        what = f"{caller} with per_light=False on a {grid} grid"
        remedy = "use a smaller grid"
    elif caller == "propagate":
        what = f"propagate with per_light=True: {n_lights} light(s) on a {grid} grid"
        remedy = ("pass per_light=False (lights in batches, only the combined shading kept) or use fewer lights"
                  if n_lights > 1 else "use a smaller grid")
    else:
        what = f"{caller}: {n_lights} light(s) on a {grid} grid, each light's data kept"
        remedy = "use fewer lights or a smaller grid (propagate(..., per_light=False) keeps only the combined shading)"
    needed = require(propagation_bytes(n_cells, n_lights, per_light, BATCH_BYTES), what, remedy, device=device)
    if not device_is_cpu(device):  # the results are copied back to host memory as well
        lights = n_lights if per_light else 0
        require((lights + 1) * n_cells * 3 * 4, what + " (its results, copied to the host)", remedy, host=True)
    return needed


def propagate(scene: Scene, method: str | None = None, combine: str | None = None, *, samples: int | None = None,
              device=None, per_light: bool = True, progress=None, client=None, bounces: int | None = None,
              cluster_theta: float | None = None, threads: int | None = None) -> Result:
    """Propagate every light through the scene and compute its shading.

    Parameters
    ----------
    scene : Scene
        Absorption grid (2D or 3D) and point lights.
    method : {"bresenham", "exact"}, optional
        ``"bresenham"`` (the paper): rays from each light to the centre of every boundary cell,
        stepped cell to cell, each visited cell counting one cell length. ``"exact"``: for every
        cell, the exact Beer-Lambert transmittance along the segment from the light to the cell
        centre (Amanatides-Woo traversal with exact lengths). Default: the scene's ``[render]``
        setting, else ``"bresenham"``.
    combine : {"mean", "sum"}, optional
        How the lights' hard shadings combine: their average (the paper's soft shadows) or sum.
    samples : int, optional
        Sub-cell samples per cell for ``method="exact"`` (stratified, anti-aliased shading);
        1 samples the cell centre.
    device : str, optional
        Warp device (``"cpu"``, ``"cuda:0"``); default Warp's default device.
    per_light : bool, optional
        Keep every light's hard shading and the blackboard (default). With False only the
        combined shading is kept (``result.per_light`` and ``result.blackboard`` are None) and
        the lights are propagated in batches whose blackboard fits ``BATCH_BYTES``: for many
        lights in large 3D grids.
    client : dask.distributed.Client, optional
        Spread the lights over the workers of a Dask cluster (``warp_mas.distributed``, which
        has the finer controls): the same shading, bit for bit, as a local run on the same kind
        of device; ``result.blackboard`` is then None (the blackboards stay on the workers), and
        ``device`` is the device every worker uses (default: each worker's own default).
    threads : int, optional
        CPU threads the kernels are split over (``warp_mas.threads``), at most: a launch too
        small to gain from them uses fewer (``warp_mas.threads.GRAIN``); default the
        ``WARP_MAS_THREADS`` environment variable, else every CPU this process may use. The
        result is bit-identical for every thread count. Ignored on a GPU.
    progress : callable, optional
        ``progress(done, total)``, called as slices of the rays (or cells) finish; the launch is
        then split into about 20 slices.
    bounces : int, optional
        Orders of diffuse reflection from the surfaces of opaque cells (``scene.albedo``) to
        add to the direct light (``warp_mas.interreflection``); default the scene's
        ``[render]`` setting, else 0 (direct light only, exactly as without it). Needs
        ``method="exact"`` and physical units: ``falloff="inverse_square"`` in 3D,
        ``"inverse"`` (flatland) in 2D.
    cluster_theta : float, optional
        With bounces: how coarsely distant surfaces are grouped (the opening criterion of the
        face tree): 0 carries the light of every face on its own (the reference, cost ~ faces
        x cells); larger is faster and rougher. Default: 0 while faces x (faces + cells) is
        below ``interreflection.PAIR_BUDGET``, else ``interreflection.THETA`` (0.3); the value
        used is ``result.stats["cluster_theta"]``.

    Returns
    -------
    Result
        ``shading`` (grid + (3,)), ``per_light`` ((n_lights,) + grid + (3,)), ``blackboard`` and
        ``stats`` (``seconds``, ``work``: cells visited by all rays, ``full``: True). ``seconds``
        leaves out compiling the kernels on a first run (``warp_mas.kernel_cache``).
    Raises
    ------
    ValueError, TypeError
        For an invalid argument, before anything is allocated.
    warp_mas.memory.InsufficientMemoryError
        (a ``MemoryError`` and a ``ValueError``) when the estimated memory (per light and cell
        with ``per_light=True``) is more than the device or host has available; the message
        names the way out (``per_light=False``, fewer lights, a smaller grid).
    """
    if client is not None:
        from .distributed import propagate_on

        if bounces or (bounces is None and scene.render.get("bounces", 0)):
            raise ValueError(f"bounces={bounces if bounces is not None else scene.render['bounces']!r} is not "
                             f"available with client= yet: propagate with bounces on one machine")

        return propagate_on(client, scene, method, combine, samples=samples, device=device, per_light=per_light,
                            progress=progress)
    method, combine, samples = resolve_settings(scene, method, combine, samples)
    bounces = resolve_bounces(scene, method, bounces)
    if cluster_theta is not None:
        from .interreflection import check_theta

        cluster_theta = check_theta(cluster_theta)
    if not isinstance(per_light, bool):
        raise TypeError(f"per_light must be True or False, got {per_light!r}")
    check_threads(threads)
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable progress(done, total) or None, got {progress!r}")
    check_memory(scene, per_light, device)
    # a first run compiles here, outside stats["seconds"]
    load_kernels(modules_for(method, *(["interreflection"] if bounces else [])), device)
    start = time.perf_counter()
    dscene = DeviceScene(scene, device, threads=threads)
    if not per_light:
        fixed, work = propagate_combined(dscene, method, combine, samples, progress)
        shading = finish_fixed(fixed, scene_constants(dscene, combine)[1])
        result = Result(shading=shading.numpy().reshape(dscene.grid + (3,)), per_light=None, blackboard=None,
                        method=method, combine=combine, lights=list(scene.lights), voxel_size=scene.voxel_size,
                        origin=tuple(scene.origin), name=scene.name, samples=samples)
        result.device_shading, result.device_per_light = shading, None
    else:
        blackboard = new_blackboard(dscene, method)
        cast(dscene, blackboard, method, samples, progress)
        per_light_shading, shading = shade(dscene, blackboard, combine)
        result = make_result(dscene, blackboard, per_light_shading, shading, scene=scene, method=method,
                             combine=combine, samples=samples, stats={})
        work = bresenham_work(dscene) if method == "bresenham" else exact_work(dscene, None, samples)
    weight = 1.0 / dscene.n_lights if combine == "mean" else 1.0
    if method == "exact":
        result._surface_source = (scene, dscene.device, np.full(dscene.n_lights, weight, np.float32))
    if bounces:
        from .interreflection import add_bounces

        add_bounces(result, scene, dscene, bounces, weight, theta=cluster_theta)
    result.stats = {"seconds": time.perf_counter() - start, "work": work, "full": True, "device": str(dscene.device)}
    if bounces:
        result.stats["cluster_theta"] = result.cluster_theta
    return result


def resolve_bounces(scene: Scene, method: str, bounces=None) -> int:
    """``bounces`` (default: the scene's ``[render]`` setting, else 0), validated against the
    method and the lights' falloff."""
    bounces = scene.render.get("bounces", 0) if bounces is None else bounces
    if isinstance(bounces, bool) or not isinstance(bounces, Integral):
        raise TypeError(f"bounces must be an int, got {bounces!r}")
    if bounces < 0:
        raise ValueError(f"bounces must be >= 0, got {bounces!r}")
    if bounces == 0:
        return 0
    if method != "exact":
        raise ValueError(f"bounces={bounces!r} needs method='exact' (diffuse reflection is carried with exact "
                         f"transmittance); got method={method!r}")
    from .interreflection import check_bounces, check_physical

    check_physical(scene.lights, scene.ndim, f"bounces={bounces!r}")
    return check_bounces(bounces)
