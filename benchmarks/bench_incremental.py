"""Benchmark: incremental frames (``warp_mas.incremental.Propagator``) against full recomputes.

A ``n^3`` scene (128^3; 64^3 with ``--quick``) under one point light near the ceiling: an
opaque floor, an opaque pillar, a tinted glass slab, and a ball of about 1% of the volume
(radius ``0.134 n``, red glass) that rolls along the floor, ``1.5`` cells a frame along x and
``0.5`` along y. For each method:

* ``incremental``: :meth:`Propagator.run` after :meth:`Propagator.move_object`, frame after
  frame (each Result dropped after use, as an animation does);
* ``full``: the same frames with ``run(full=True)`` (upload of the whole grid, zeroed
  blackboard, every ray or cell, shading of every cell); each frame is checked against the
  incremental one. ``seconds_propagate`` is :func:`warp_mas.propagate` of the first frame for
  reference (it also builds the device scene and the blackboard).

Times are the best over the frames (``*_median`` columns: the median), since other load on the
machine only adds time; work is the median (it hardly varies).

``work`` is ray steps (Bresenham: of the recast rays, once for the removal and once for the
re-adding) or exact-mode cell-segment steps (``warp_mas.propagate.exact_work``). Kernels are
compiled before timing.

Usage::

    python benchmarks/bench_incremental.py [--quick] [--device cpu] [--frames 5]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

import warp_mas as wm
from warp_mas.incremental import Propagator
from warp_mas.objects import Box, Sphere, rasterize

#: The ball's step per frame, (z, y, x) in cells.
STEP = (0.0, 0.5, 1.5)


def make_scene(n: int) -> wm.Scene:
    """The rolling-ball scene at ``n^3``; object 3 is the ball."""
    s = n / 128.0
    radius = 0.1337 * n  # 4/3 pi r^3 = 1% of n^3
    floor = max(1, int(round(4 * s)))
    objects = [
        Box(min=(0, 0, 0), max=(floor, n, n)),                                                 # floor
        Box(min=(floor, 88 * s, 92 * s), max=(80 * s, 100 * s, 104 * s)),                      # pillar
        Box(min=(floor, 20 * s, 96 * s), max=(40 * s, 60 * s, 100 * s), material=(0.05, 0.5, 0.6)),  # glass
        Sphere(center=(floor + radius, 56 * s, 24 * s), radius=radius, material=(0.3, 0.8, 0.8)),    # ball
    ]
    absorption = rasterize(objects, (n, n, n))
    light = wm.PointLight(position=(0.9 * n + 0.5, 0.45 * n, 0.55 * n))
    return wm.Scene(absorption=absorption, lights=[light], objects=objects, name=f"rolling_ball_{n}")


def run(quick: bool = False, device: str = "cpu", frames: int | None = None) -> list[dict]:
    """Incremental frame vs full recompute, both methods; one row per method."""
    n = 64 if quick else 128
    frames = frames or (3 if quick else 5)
    scene = make_scene(n)
    ball = 3
    grid = "x".join(str(v) for v in scene.shape)
    ball_cells = int(np.count_nonzero(np.any(scene.objects[ball].mask(scene.shape)[..., None], axis=-1)))
    rows = []
    for method in ("bresenham", "exact"):
        wm.propagate(scene, method, device=device)  # compile / load kernels
        seconds_propagate = math.inf
        for _ in range(2):
            start = time.perf_counter()
            wm.propagate(scene, method, device=device)
            seconds_propagate = min(seconds_propagate, time.perf_counter() - start)

        # warm-up propagator (compiles the incremental kernels)
        warm = Propagator(scene, method, device=device, memory_cap_bytes=float("inf"))
        warm.run()
        warm.move_object(ball, STEP)
        warm.run()

        # the incremental frames run back to back (as in an animation), then the full ones
        inc = Propagator(scene, method, device=device, memory_cap_bytes=float("inf"))
        inc.run()
        t_inc, w_inc, rays, cells, changed, shadings = [], [], [], [], [], []
        for f in range(1, frames + 1):
            inc.move_object(ball, tuple(f * v for v in STEP))
            r_inc = inc.run()
            assert not r_inc.stats["full"]
            t_inc.append(r_inc.stats["seconds"])
            w_inc.append(r_inc.stats["work"])
            rays.append(r_inc.stats["rays"])
            cells.append(r_inc.stats["cells"])
            changed.append(r_inc.stats["changed_cells"])
            shadings.append(r_inc.shading.copy())  # the Result itself is dropped, as in an animation
            del r_inc
        full = Propagator(scene, method, device=device, memory_cap_bytes=float("inf"))
        full.run()
        t_full, w_full, errors = [], [], []
        for f in range(1, frames + 1):
            full.move_object(ball, tuple(f * v for v in STEP))
            r_full = full.run(full=True)
            assert r_full.stats["full"]
            t_full.append(r_full.stats["seconds"])
            w_full.append(r_full.stats["work"])
            errors.append(float(np.abs(shadings[f - 1] - r_full.shading).max()))
            del r_full
        work_full = statistics.median(w_full)
        work_inc = statistics.median(w_inc)
        seconds_full = min(t_full)  # best of the frames: this machine's other load only adds time
        seconds_inc = min(t_inc)
        rows.append(dict(
            case="rolling_ball", impl="warp", method=method, grid=grid, device=str(device), frames=frames,
            ball_cells=ball_cells, changed_cells=int(statistics.median(changed)),
            rays=int(statistics.median(rays)), cells=int(statistics.median(cells)),
            work_full=int(work_full), work_incremental=int(work_inc), work_ratio=work_inc / work_full,
            seconds_full=seconds_full, seconds_incremental=seconds_inc, time_ratio=seconds_inc / seconds_full,
            seconds_propagate=seconds_propagate, max_abs_error=max(errors),
            seconds_full_median=statistics.median(t_full), seconds_incremental_median=statistics.median(t_inc),
            memory_bytes=int(inc.memory_bytes),
        ))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="64^3 instead of 128^3, fewer frames")
    parser.add_argument("--device", default="cpu", help="Warp device (cpu, cuda:0)")
    parser.add_argument("--frames", type=int, default=None, help="frames to time (default 5, quick 3)")
    args = parser.parse_args(argv)
    from warp_mas.quiet import quiet_warp

    quiet_warp()
    for row in run(args.quick, args.device, args.frames):
        print(f"{row['case']} {row['method']:>9} grid {row['grid']} ({row['device']}, best of {row['frames']} frames): "
              f"work {row['work_incremental']:,} / {row['work_full']:,} = {row['work_ratio']:.3f}x, "
              f"time {row['seconds_incremental'] * 1e3:.1f} / {row['seconds_full'] * 1e3:.1f} ms = "
              f"{row['time_ratio']:.3f}x  (propagate {row['seconds_propagate'] * 1e3:.1f} ms; "
              f"{row['changed_cells']} cells changed, {row['rays']} rays / {row['cells']} cells recomputed, "
              f"max |error| {row['max_abs_error']:.1e}, {row['memory_bytes'] / 2**20:.1f} MiB held)")


if __name__ == "__main__":
    main()
