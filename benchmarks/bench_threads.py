"""Benchmark: CPU threads (``warp_mas.threads``): one thread and N threads side by side.

For each case the same call runs with ``threads=1`` and ``threads=N`` (N: ``--threads``, else
``WARP_MAS_THREADS``, else every CPU this process may use), alternating, best of ``repeats``
each (2 with --quick, else 5), after a warm-up (compilation excluded). Rows:

* ``impl: warp-cpu`` with ``threads``, ``seconds`` (and ``steps_per_s`` where steps are
  counted);
* ``impl: ratio``: ``speedup`` = the median over rounds of seconds(1) / seconds(N) (each
  round's two runs are next to each other in time; ``best_of`` is the ratio of the fastest
  runs) and ``efficiency`` = speedup / N;
  the issue's goal is a speedup of at least 1.8 with 2 threads. ``cpu_ratio`` is the
  process's CPU seconds with N threads over those with one: what the split costs in work
  (1.0 is free), which stays meaningful when other processes share the machine and the
  wall-clock speedup does not. ``predicted`` is the speedup N idle cores would give from the
  CPU seconds measured: the one-thread CPU time over the CPU time outside the split launches
  plus each split launch's CPU time over N (``ThreadClock``): it counts the serial parts and
  the cost of splitting, not unequal pieces or memory-bandwidth limits;
* ``impl: ceiling`` (N > 1): what the machine gives N independent copies of the case's
  one-thread job: N processes run it at once, and their summed calls per second over one
  process alone (alternated over five rounds, the median of the rounds' ratios). They
  share only the machine (caches, memory bandwidth, other tenants), so no split over threads
  can beat it; the ratio row's ``ceiling`` repeats it and ``of_ceiling`` = speedup / ceiling;
* ``warp-cpu-deposit`` (Bresenham cases): the deposit alone, 1 and N threads, and its ratio
  (:func:`deposit_case`): the split without the memory-bound passes around it;
* ``numpy`` and the whole ``propagate`` / NumPy ratio at 2D 512^2, on one thread (goal >= 10)
  and on N threads, each in its steady state, and on one thread right after a NumPy run
  (caches cold: :func:`numpy_ratio_case`);
* ``astra``: ASTRA Toolbox's CPU ``line_fanflat`` projector (``pip install astra-toolbox``;
  the rows are skipped when it is missing) on the rays of Bresenham mode: from the light to
  every boundary cell centre (four flat fan-beam detectors, one on each edge), 2D 512^2 and
  2048^2. ``visits`` is the number of weights in ASTRA's projection matrix (pixels the lines
  cross: ASTRA follows each whole line across the grid, so past the light too),
  ``visits_per_s`` over one forward projection; beside it our Bresenham ``steps_per_s`` on
  one thread (the deposit alone, as the ASTRA projection holds no shading) and per core; at
  512^2 also exact mode's gather alone, in cells its segments cross per second (cells jumped
  across in empty bricks count: not loop iterations).

Cases: 3D 128^3 exact and Bresenham (one light), 2D 1024^2 Bresenham, ``vjp`` at 2D 512^2
exact, a 512^2 camera view of a 128^3 scene; ``--quick`` shrinks them.

Usage::

    python benchmarks/bench_threads.py [--quick] [--threads N]
    python benchmarks/run.py --only threads
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import warp as wp

import warp_mas as wm
from warp_mas.blackboard import Blackboard
from warp_mas.device_scene import DeviceScene
from warp_mas.numpy_baseline import bresenham_blackboard
from warp_mas.propagate import cast
from warp_mas import threads as th
from warp_mas.threads import default_threads

from common import medium_3d, room_2d


class ThreadClock:
    """Records, for every split launch (``warp_mas.threads.run_workers``), each worker
    thread's CPU seconds, for the ``predicted`` speedup: what N idle cores would take is about
    the CPU time outside the split launches plus each launch's share per worker (CPU seconds
    grow alike for both runs when other processes share the caches). It leaves out the
    imbalance of unequal pieces (the orthant groups of a light near a wall) and memory
    bandwidth."""

    def __init__(self):
        self.launches = []
        self._original = th.run_workers

    def __enter__(self):
        def timed_run(work, threads):
            times = [0.0] * max(1, threads)

            def timed(worker):
                start = time.thread_time()
                try:
                    work(worker)
                finally:
                    times[worker] = time.thread_time() - start

            self._original(timed, threads)
            self.launches.append(times)

        th.run_workers = timed_run
        return self

    def __exit__(self, *exc):
        th.run_workers = self._original

    def critical_path(self, cpu_total: float) -> float:
        """CPU seconds outside the split launches plus each launch's CPU seconds shared evenly
        by its workers (the pieces are handed out as threads free up; on a loaded machine the
        longest worker says more about the scheduler than about the split)."""
        inside = sum(sum(t) for t in self.launches)
        return max(0.0, cpu_total - inside) + sum(sum(t) / len(t) for t in self.launches)


def side_by_side(fn, n_threads: int, repeats: int, before=None) -> dict:
    """Timings of ``fn(threads)`` for 1 and ``n_threads``, alternating runs (so that load from
    other processes falls on both alike); returns ``{threads: (seconds, value, cpu_seconds,
    critical_path, rounds)}``: wall-clock and process CPU seconds (all threads) of the fastest
    run, and every run's seconds in order (``rounds``, for the per-round ratios of
    :func:`rows_of`). On a loaded machine the CPU seconds still show what the threads cost:
    about the same for N threads as for one means the split adds little work. ``before(t)``,
    if given, runs untimed before each timed run (another implementation to alternate with)."""
    counts = (1,) if n_threads == 1 else (1, n_threads)
    for t in counts:
        fn(t)  # warm-up: compile, load, fill the buffer pools
    best = {t: (float("inf"), None, None, None) for t in counts}
    rounds = {t: [] for t in counts}
    for _ in range(repeats):
        for t in counts:
            if before is not None:
                before(t)
            with ThreadClock() as clock:
                start, cpu = time.perf_counter(), time.process_time()
                value = fn(t)
                seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
            rounds[t].append(seconds)
            if seconds < best[t][0]:
                best[t] = (seconds, value, cpu, clock.critical_path(cpu))
    return {t: best[t] + (rounds[t],) for t in counts}


def round_ratio(one: list[float], other: list[float]) -> float:
    """The median over rounds of ``one[i] / other[i]``: each round's two runs are next to each
    other in time, so a slow spell of the host (other tenants, its memory bandwidth) falls on
    both, where the ratio of the two fastest runs can pair a quiet moment with a loud one."""
    import statistics

    return statistics.median(a / b for a, b in zip(one, other))


def rows_of(case: str, timings: dict, steps=None, **extra) -> list[dict]:
    rows = []
    for t, (seconds, _value, cpu, _path, _rounds) in timings.items():
        row = dict(case=case, impl="warp-cpu", threads=t, seconds=seconds, cpu_seconds=cpu, **extra)
        if steps is not None:
            row.update(steps=steps, steps_per_s=steps / seconds)
        rows.append(row)
    counts = sorted(timings)
    if len(counts) == 2:
        n = counts[1]
        speedup = round_ratio(timings[1][4], timings[n][4])
        rows.append(dict(case=case, impl="ratio", of=f"threads={n}/threads=1", metric="speedup", value=speedup,
                         best_of=timings[1][0] / timings[n][0], efficiency=speedup / n,
                         cpu_ratio=timings[n][2] / timings[1][2],
                         predicted=timings[1][2] / timings[n][3], target=">= 1.8 with 2 threads"))
    return rows


def propagate_job(scene, method: str):
    return lambda t: wm.propagate(scene, method, device="cpu", threads=t)


def vjp_job(n_grid: int):
    scene = room_2d(n_grid, 1, haze=True, light_offset=0.25)
    cot = np.random.default_rng(0).normal(size=scene.shape + (3,)).astype(np.float32)
    return lambda t: wm.vjp(scene, cot, "exact", device="cpu", threads=t)


def view_job(n_grid: int, size: int):
    from bench_render import make_scene

    from warp_mas.render import Camera, ViewRenderer

    scene = make_scene(n_grid)
    result = wm.propagate(scene, "bresenham", device="cpu")
    camera = Camera.from_scene(scene).replace(size=(size, size))
    renderers = {}
    image = wp.empty((size, size), dtype=wp.vec3, device="cpu")

    def render(t):
        if t not in renderers:
            renderers[t] = ViewRenderer(scene, result, device="cpu", threads=t)
        renderers[t].launch(camera, image)
        return image.numpy().copy()

    return render


def sizes(quick: bool) -> tuple[int, int, int, int, int]:
    """``(3D grid, 2D grid, vjp grid, view grid, view image size)``."""
    return (64, 512, 256, 64, 256) if quick else (128, 1024, 512, 128, 512)


def jobs(quick: bool) -> dict:
    """The threads cases: ``name -> (case label, extra row fields, job factory)``; a job is
    ``fn(threads)``, its result compared across thread counts by ``same``."""
    n3, n2, nv, ni, size = sizes(quick)
    return {
        "3d_exact": (f"3d_{n3}_1light_exact", dict(method="exact", grid=[n3] * 3, lights=1),
                     lambda: propagate_job(medium_3d(n3, 1), "exact")),
        "3d_bresenham": (f"3d_{n3}_1light_bresenham", dict(method="bresenham", grid=[n3] * 3, lights=1),
                         lambda: propagate_job(medium_3d(n3, 1), "bresenham")),
        "2d_bresenham": (f"2d_{n2}_1light_bresenham", dict(method="bresenham", grid=[n2] * 2, lights=1),
                         lambda: propagate_job(room_2d(n2, 1), "bresenham")),
        "vjp": (f"vjp_2d_{nv}_exact", dict(grid=[nv] * 2, lights=1), lambda: vjp_job(nv)),
        "view": (f"view_{size}_of_{ni}^3", dict(grid=[ni] * 3, image=[size, size]), lambda: view_job(ni, size)),
    }


def same(a, b):
    """Assert two results of a job equal, bit for bit."""
    if isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, dict):
        np.testing.assert_array_equal(a["absorption"], b["absorption"])
    else:
        np.testing.assert_array_equal(a.shading, b.shading)


def threads_case(name: str, quick: bool, n: int, repeats: int) -> list[dict]:
    case, extra, factory = jobs(quick)[name]
    timings = side_by_side(factory(), n, repeats)
    for t in timings:
        same(timings[t][1], timings[1][1])
    first = timings[1][1]
    steps = first.stats["work"] if hasattr(first, "stats") else None
    return rows_of(case, timings, steps=steps, **extra)


def deposit_case(name: str, quick: bool, n: int, repeats: int) -> list[dict]:
    """The Bresenham deposit alone (``cast``: the orthant split with its spills on N threads,
    the plain launch on one) into a zeroed blackboard, without the passes around it (zeroing,
    ``1 - a``, shading), which stream memory; alternated, median of per-round ratios, records
    compared bit for bit. It separates how the split scales from how the whole call does."""
    case, extra, _factory = jobs(quick)[name]
    n3, n2 = sizes(quick)[:2]
    scene = medium_3d(n3, 1) if name.startswith("3d") else room_2d(n2, 1)
    counts = (1,) if n == 1 else (1, n)
    scenes = {t: DeviceScene(scene, "cpu", threads=t) for t in counts}
    boards = {t: Blackboard(1, scene.shape, "cpu", threads=t) for t in counts}
    for t in counts:
        _ = scenes[t].absorption, scenes[t].all_rays
        cast(scenes[t], boards[t], "bresenham", 1)  # warm-up: compile, group the rays
    rounds = {t: [] for t in counts}
    for _ in range(repeats):
        for t in counts:
            boards[t].zero()
            start = time.perf_counter()
            cast(scenes[t], boards[t], "bresenham", 1)
            rounds[t].append(time.perf_counter() - start)
    for t in counts:
        np.testing.assert_array_equal(boards[t].records.numpy(), boards[1].records.numpy())
    steps = int(scenes[1].ray_steps.numpy().sum())
    rows = [dict(case=case, impl="warp-cpu-deposit", threads=t, seconds=min(r), steps=steps, steps_per_s=steps / min(r))
            for t, r in rounds.items()]
    if n > 1:
        rows.append(dict(case=case, impl="ratio", of=f"deposit alone threads={n}/threads=1", metric="speedup",
                         value=round_ratio(rounds[1], rounds[n]), best_of=min(rounds[1]) / min(rounds[n]),
                         target="report (the whole call's 1.8x goal is the row above)"))
    return rows


# --------------------------------------------------------------------------- the machine's ceiling


def ceiling_worker(name: str, quick: bool):
    """One process of :func:`ceiling_case`: build the job, time one call (``ready <seconds>``),
    then for every line ``K`` on stdin run the job ``K`` times on one thread and print the
    median seconds per call, until stdin ends."""
    import statistics
    import sys

    wp.config.quiet = True  # stdout carries the handshake
    fn = jobs(quick)[name][2]()
    start = time.perf_counter()
    fn(1)
    print(f"ready {time.perf_counter() - start}", flush=True)
    for line in sys.stdin:
        calls = []
        for _ in range(int(line)):
            start = time.perf_counter()
            fn(1)
            calls.append(time.perf_counter() - start)
        print(json.dumps({"median": statistics.median(calls)}), flush=True)


def ceiling_case(name: str, quick: bool, n: int, rounds: int = 5) -> dict:
    """What the machine gives ``n`` independent copies of a case's one-thread job: ``n``
    processes run it at once, and their summed calls per second are compared with one of them
    running alone. Alone and together alternate for ``rounds`` rounds of about a second each,
    and the ceiling is the median of the rounds' ratios (:func:`round_ratio`'s reasoning).
    The processes share nothing but the machine (its caches and memory bandwidth), so no split
    of the job over threads can beat this; ``of_ceiling`` on the threads row is the speedup
    over it."""
    import subprocess
    import sys

    command = [sys.executable, __file__, "--ceiling-worker", name] + (["--quick"] if quick else [])
    env = dict(os.environ, WARP_MAS_THREADS="1")
    procs = [subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
             for _ in range(n)]

    def next_line(proc, starts: str) -> str:
        for line in proc.stdout:
            if line.startswith(starts):
                return line
        raise RuntimeError(f"a ceiling worker for {name!r} ended early (exit status {proc.wait()})")

    def run(chosen, calls: int) -> list[float]:
        for proc in chosen:
            proc.stdin.write(f"{calls}\n")
            proc.stdin.flush()
        return [json.loads(next_line(proc, "{"))["median"] for proc in chosen]

    try:
        first = max(float(next_line(proc, "ready").split()[1]) for proc in procs)
        calls = int(max(3, min(50, round(1.0 / max(first, 1e-3)))))
        alone, together = [], []
        for _ in range(rounds):
            alone.append(run(procs[:1], calls)[0])
            together.append(run(procs, calls))
    finally:
        for proc in procs:
            proc.stdin.close()  # end of input: the worker's loop ends, and so does the worker
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    import statistics

    throughput = statistics.median(a * sum(1.0 / t for t in times) for a, times in zip(alone, together))
    return dict(case=jobs(quick)[name][0], impl="ceiling", of=f"{n} processes at once / 1 process", metric="throughput",
                value=throughput, seconds_alone=min(alone), seconds_together=[min(t) for t in zip(*together)],
                calls=calls, rounds=rounds)


def numpy_ratio_case(n: int, repeats: int) -> list[dict]:
    """The whole ``propagate`` against the NumPy baseline at 2D 512^2 (one light), each in its
    steady state: before each one-thread round NumPy runs twice (the first untimed) and
    ``propagate`` once right after it (timed, the ``after_numpy`` row), then the timed
    ``propagate`` runs of the round; the per-round ratios (:func:`round_ratio`) pair runs next
    to each other in time.

    Why both: NumPy's run pushes hundreds of MB through the allocator and the caches, so a
    ``propagate`` right after it finds its 17 MB (blackboard, grids, output) in none of them
    and is ~30% slower, even in its Python parts; NumPy is not slowed by a run of ours. The
    steady state is what a caller that runs either again and again sees."""
    scene = room_2d(512, 1)
    numpy_rounds, after_numpy = [], []

    def numpy_run():
        bresenham_blackboard(scene.absorption, scene.light_positions, np.float32)

    def before(t):
        if t == 1:
            numpy_run()
            start = time.perf_counter()
            numpy_run()
            numpy_rounds.append(time.perf_counter() - start)
            start = time.perf_counter()
            wm.propagate(scene, device="cpu", threads=1)
            after_numpy.append(time.perf_counter() - start)

    numpy_run()  # warm-up
    timings = side_by_side(lambda t: wm.propagate(scene, device="cpu", threads=t), n, repeats, before=before)
    rows = [dict(case="2d_512_1light", impl="numpy", threads=1, seconds=min(numpy_rounds))]
    rows += rows_of("2d_512_1light", timings, steps=timings[1][1].stats["work"], method="bresenham")
    for t, (seconds, _, cpu, _path, rounds) in timings.items():
        rows.append(dict(case="2d_512_1light", impl="ratio", of=f"warp-cpu(threads={t})/numpy", metric="speedup",
                         value=round_ratio(numpy_rounds, rounds), best_of=min(numpy_rounds) / seconds,
                         target=">= 10 on one thread" if t == 1 else "report"))
    rows.append(dict(case="2d_512_1light", impl="ratio", of="warp-cpu(threads=1, right after numpy)/numpy",
                     metric="speedup", value=round_ratio(numpy_rounds, after_numpy),
                     best_of=min(numpy_rounds) / min(after_numpy), target="report: caches cold"))
    return rows


def _astra_geometry(n: int, light_yx):
    """ASTRA ``fanflat_vec`` vectors: the source at the light, one flat detector per grid edge
    with a pixel at each boundary cell centre of that edge (``n`` pixels, spacing 1).

    ASTRA's 2D volume is centred on the origin, ``x`` along columns and ``y`` along rows; a
    row/column index ``i`` has its centre at ``i + 0.5 - n / 2`` (any mirror of this leaves the
    rays' lengths, and so the work, as they are)."""
    def centre(i):
        return i + 0.5 - n / 2

    sy, sx = centre(light_yx[0] - 0.5), centre(light_yx[1] - 0.5)
    mid = centre((n - 1) / 2)
    edges = [(centre(0), mid, 0.0, 1.0), (centre(n - 1), mid, 0.0, 1.0),  # rows 0 and n-1: along x
             (mid, centre(0), 1.0, 0.0), (mid, centre(n - 1), 1.0, 0.0)]  # columns 0 and n-1: along y
    return np.array([[sx, sy, dx, dy, ux, uy] for dy, dx, uy, ux in edges], dtype=np.float64)


def astra_case(n_grid: int, repeats: int, exact: bool = False) -> list[dict]:
    try:
        import astra
    except ImportError as exc:
        return [dict(case=f"astra_2d_{n_grid}", impl="skipped", reason=f"astra-toolbox not importable: {exc}")]
    scene = room_2d(n_grid, 1)
    light = scene.lights[0].position
    vol = astra.create_vol_geom(n_grid, n_grid)
    proj = astra.create_proj_geom("fanflat_vec", n_grid, _astra_geometry(n_grid, light))
    pid = astra.create_projector("line_fanflat", proj, vol)
    matrix = astra.matrix.get(astra.projector.matrix(pid))
    visits = int(matrix.nnz)
    del matrix
    image = np.ascontiguousarray(scene.absorption[..., 0])
    sid, _ = astra.create_sino(image, pid)  # warm-up
    astra.data2d.delete(sid)

    def project(_t):
        sino_id, sino = astra.create_sino(image, pid)
        astra.data2d.delete(sino_id)
        return sino

    seconds, _, cpu, _, _ = side_by_side(project, 1, repeats)[1]
    astra.projector.delete(pid)
    rows = [dict(case=f"astra_2d_{n_grid}", impl="astra-line_fanflat", threads=1, rays=4 * n_grid, visits=visits,
                 seconds=seconds, cpu_seconds=cpu, visits_per_s=visits / seconds, visits_per_cpu_s=visits / cpu)]
    # ours: the Bresenham deposit alone (no shading), one thread, the same rays
    dscene = DeviceScene(scene, "cpu", threads=1)
    _ = dscene.absorption, dscene.all_rays

    def deposit(_t):
        board = Blackboard(1, dscene.grid, dscene.device)
        cast(dscene, board, "bresenham", 1)
        return board

    ours_s, board, ours_cpu, _, _ = side_by_side(deposit, 1, repeats)[1]
    steps = board.total_count()
    rows.append(dict(case=f"astra_2d_{n_grid}", impl="warp-cpu-deposit", threads=1, rays=dscene.n_rays, steps=steps,
                     seconds=ours_s, cpu_seconds=ours_cpu, steps_per_s=steps / ours_s,
                     steps_per_cpu_s=steps / ours_cpu))
    rows.append(dict(case=f"astra_2d_{n_grid}", impl="ratio", of="warp-cpu-deposit steps/s / astra visits/s",
                     metric="per core", value=(steps / ours_s) / (visits / seconds),
                     cpu_ratio=(steps / ours_cpu) / (visits / cpu), target=">= 1"))
    if exact:
        rows += _astra_exact_rows(scene, n_grid, repeats, visits / seconds)
    return rows


def _astra_exact_rows(scene, n_grid: int, repeats: int, astra_visits_per_s: float) -> list[dict]:
    """Exact mode's gather alone (no shading), one thread, beside ASTRA: ``crossed`` is the
    cells its segments cross (``propagate.exact_work``: the L1 distance from the light's cell
    to each cell, plus one). The march jumps across empty bricks and skips what lies outside
    the absorbing box, so it iterates fewer times than that: these are cells covered per
    second, not loop iterations (which no counter measures)."""
    from warp_mas.propagate import exact_work

    dscene = DeviceScene(scene, "cpu", threads=1)
    _ = dscene.extinction, dscene.bricks, dscene.box_lo, dscene.all_cells

    def gather(_t):
        board = Blackboard(1, dscene.grid, dscene.device, floating=True, zeroed=False)
        cast(dscene, board, "exact", 1)
        return board

    ours_s, _board, ours_cpu, _, _ = side_by_side(gather, 1, repeats)[1]
    crossed = exact_work(dscene, None, 1)
    return [dict(case=f"astra_2d_{n_grid}", impl="warp-cpu-exact-gather", threads=1, cells=dscene.n_cells,
                 crossed=crossed, seconds=ours_s, cpu_seconds=ours_cpu, crossed_per_s=crossed / ours_s),
            dict(case=f"astra_2d_{n_grid}", impl="ratio", of="warp-cpu-exact cells crossed/s / astra visits/s",
                 metric="per core", value=(crossed / ours_s) / astra_visits_per_s, target="report",
                 note="cells crossed, counting those jumped across in empty bricks and outside the absorbing "
                      "box: not march iterations, which are far fewer (docs/threads.md)")]


def run(quick: bool = False, device: str = "cpu", threads: int | None = None) -> list[dict]:
    if not wp.get_device(device).is_cpu:
        return [dict(case="threads", impl="skipped", reason=f"CPU threads only; device {device}")]
    n = int(threads or default_threads())
    repeats = 2 if quick else 5
    rows = [dict(case="threads", impl="info", threads=n, cpus=default_threads(), quick=quick)]
    for name in jobs(quick):
        case_rows = threads_case(name, quick, n, repeats)
        if n > 1:
            ceiling = ceiling_case(name, quick, n)
            ratio = case_rows[-1]
            ratio["ceiling"] = ceiling["value"]
            ratio["of_ceiling"] = ratio["value"] / ceiling["value"]
            case_rows.append(ceiling)
        rows += case_rows
        if name.endswith("bresenham"):
            rows += deposit_case(name, quick, n, 2 * repeats + 1)
    rows += numpy_ratio_case(n, 5)
    for n_grid in ((512,) if quick else (512, 2048)):
        rows += astra_case(n_grid, repeats, exact=n_grid == 512)  # a 2048^2 exact pass is 7 s
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--threads", type=int, default=None, help="N (default: WARP_MAS_THREADS, else every CPU)")
    parser.add_argument("--ceiling-worker", metavar="JOB", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.ceiling_worker:
        ceiling_worker(args.ceiling_worker, args.quick)
        return
    for row in run(quick=args.quick, threads=args.threads):
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
