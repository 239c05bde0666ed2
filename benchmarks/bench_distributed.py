"""Benchmark: lights on a Dask cluster of 1 worker against 2 workers (``warp_mas.distributed``).

The 80^3 exact scene of ``common.medium_3d`` with 16 lights, ``per_light=False``, on the CPU:

* ``local``: ``wm.propagate`` in this process (one CPU thread);
* ``dask-1-worker`` / ``dask-2-workers``: ``wm.propagate(..., client=...)`` on a
  ``LocalCluster(n_workers=k, threads_per_worker=1, processes=True)``, every process with
  ``WARP_MAS_THREADS=1``. Both clusters are up at once (idle workers cost nothing); each
  implementation is timed after a warm-up run (the workers load Warp and its kernels once),
  the three interleaved, best of ``repeats``. Every distributed shading is checked to equal the local
  one bit for bit (``equal_to_local``).

A ``ratio`` row gives 2 workers against 1 (target >= 1.6x on a 2-core machine; other load on
the machine lowers it: ``task_cpu_seconds`` well below ``task_seconds`` shows the workers
waiting for a core). ``overhead`` rows give the cost of distribution per task:
``from_80^3`` is ``(1-worker time - local time) / tasks``; ``round_trip`` is the wall time per
task of 32 one-light tasks on a 4^3 grid (scheduling, argument and result transfer, the
worker's cached scene). ``scatter`` rows time the broadcast of a 128^3 scene (absorption:
25 MB) to every worker, for ``docs/distributed.md``.

Usage::

    python benchmarks/bench_distributed.py [--quick]
    python benchmarks/bench_distributed.py --plan    # the measured inputs of docs/distributed.md
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

import warp_mas as wm

from common import best_of, medium_3d

N, LIGHTS = 80, 16


def _cluster(n_workers: int):
    import logging
    import warnings

    from distributed import Client, LocalCluster

    warnings.filterwarnings("ignore", message="Port .* is already in use")
    logging.getLogger("distributed").setLevel(logging.ERROR)

    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return cluster, Client(cluster)


def run(quick: bool = False, device: str = "cpu"):
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        yield dict(case="distributed", impl="skipped", reason=f"{exc}: pip install 'warp-mas[distributed]'")
        return
    from warp_mas.distributed import propagate_on

    os.environ["WARP_MAS_THREADS"] = "1"  # this process and the workers it starts
    repeats = 3
    scene = medium_3d(N, LIGHTS)
    case = f"distributed_{N}^3_exact_{LIGHTS}lights"
    wm.propagate(scene, method="exact", device=device, per_light=False)  # compile
    clusters = {k: _cluster(k) for k in (1, 2)}
    try:
        impls = {"local": lambda: wm.propagate(scene, method="exact", device=device, per_light=False)}
        for k, (_, client) in clusters.items():
            impls[f"dask-{k}-worker{'s' if k > 1 else ''}"] = (
                lambda client=client: propagate_on(client, scene, method="exact", device=device, per_light=False))
        results = {name: fn() for name, fn in impls.items()}  # warm-up: the workers load Warp and the kernels
        best = dict.fromkeys(impls, float("inf"))
        for _ in range(repeats):  # interleaved, so that a burst of other load hits every one alike
            for name, fn in impls.items():
                seconds, res = best_of(fn, 1)
                if seconds < best[name]:  # the stats reported are the best run's
                    best[name], results[name] = seconds, res
        local = results["local"]
        yield dict(case=case, impl="local", grid=list(scene.shape), lights=LIGHTS, method="exact",
                   seconds=best["local"], steps=local.stats["work"])
        for name, res in results.items():
            if name == "local":
                continue
            yield dict(case=case, impl=name, workers=res.stats["workers"], grid=list(scene.shape), lights=LIGHTS,
                       method="exact", seconds=best[name], tasks=res.stats["tasks"],
                       task_seconds=res.stats["task_seconds"], task_cpu_seconds=res.stats["task_cpu_seconds"],
                       share_seconds=res.stats["share_seconds"],
                       equal_to_local=bool(np.array_equal(res.shading, local.shading)))
        one = results["dask-1-worker"]
        yield dict(case="overhead", impl="from_80^3", workers=1, tasks=one.stats["tasks"],
                   seconds_per_task=(best["dask-1-worker"] - best["local"]) / one.stats["tasks"])
        client = clusters[1][1]
        tiny = wm.Scene(np.zeros((4, 4, 4, 3), np.float32),
                        [wm.PointLight((1.5, 1.5 + 0.02 * k, 2.5)) for k in range(32)], name="tiny")

        def go_tiny():
            return propagate_on(client, tiny, method="exact", device=device, per_light=False, batch_lights=1)

        go_tiny()
        t_tiny, _ = best_of(go_tiny, 3)
        yield dict(case="overhead", impl="round_trip", workers=1, tasks=32, seconds_per_task=t_tiny / 32)
        client = clusters[2][1]
        big = wm.Scene(np.zeros((128, 128, 128, 3), np.float32), [wm.PointLight((64.5, 64.5, 64.5))],
                       name="scatter128")
        start = time.perf_counter()
        future = client.scatter(big, broadcast=True, hash=False)
        scatter = time.perf_counter() - start
        del future
        nbytes = big.absorption.nbytes
        yield dict(case="scatter", impl="broadcast_128^3", workers=2, bytes=nbytes, seconds=scatter,
                   bytes_per_s_per_worker=2 * nbytes / scatter)
        yield dict(case=case, impl="ratio", fast="dask-2-workers", slow="dask-1-worker",
                   ratio=best["dask-1-worker"] / best["dask-2-workers"], target=">= 1.6x (2 workers vs 1)",
                   note="measured side by side; other processes on the machine lower it")
    finally:
        for cluster, client in clusters.values():
            client.close()
            cluster.close()


def plan_rows(n: int = 256):
    """The measured inputs of ``docs/distributed.md`` at ``n^3`` (not part of the benchmark
    group: about half a minute): the client's EXR write of one frame, the scatter of the scene
    to two workers, the transfer and the addition of one task's fixed-point sum, the worker's
    upload of the scene (``DeviceScene``: extinction and bricks)."""
    import tempfile
    from pathlib import Path

    from warp_mas.device_scene import DeviceScene
    from warp_mas.distributed import _merge
    from warp_mas.io.exr import write_exr
    from warp_mas.result import Result

    rng = np.random.default_rng(0)
    grid = (n, n, n)
    cells = n ** 3
    z, y, x = np.meshgrid(*[np.arange(n, dtype=np.float32) + 0.5] * 3, indexing="ij", sparse=True)
    r2 = (z - n + 0.5) ** 2 + (y - n / 2) ** 2 + (x - n / 2) ** 2
    shading = np.repeat((1.0 / (1.0 + r2))[..., None], 3, axis=-1).astype(np.float32)  # smooth, as a shading is
    lights = [wm.PointLight((n - 0.5, n / 2, n / 2))]
    result = Result(shading=shading, per_light=shading[None], blackboard=None, method="exact", combine="mean",
                    lights=lights, name="plan")
    with tempfile.TemporaryDirectory() as folder:
        for layers in (False, True):
            seconds, _ = best_of(lambda: write_exr(Path(folder) / "frame.exr", result, per_light=layers), 2)
            nbytes = shading.nbytes * (2 if layers else 1)
            yield dict(case="plan", impl=f"exr_write_{n}^3" + ("_with_1_light_layer" if layers else ""),
                       bytes=nbytes, seconds=seconds, bytes_per_s=nbytes / seconds)
    scene = wm.Scene(np.where(rng.random(grid + (1,)) < 0.1, 0.5, 0.0).astype(np.float32).repeat(3, -1), lights,
                     name="plan")
    seconds, _ = best_of(lambda: (lambda d: (d.extinction, d.bricks))(DeviceScene(scene, "cpu")), 2)
    yield dict(case="plan", impl=f"device_scene_{n}^3_exact_cpu", seconds=seconds)
    fixed = {"fixed": rng.integers(0, 2**61, size=(cells, 3), dtype=np.int64), "per_light": None, "work": 0,
             "devices": set(), "seconds": 0.0, "cpu_seconds": 0.0, "tasks": 1}
    seconds, _ = best_of(lambda: _merge(fixed, fixed), 3)
    yield dict(case="plan", impl=f"merge_{n}^3", bytes=fixed["fixed"].nbytes, seconds=seconds)
    cluster, client = _cluster(2)
    try:
        start = time.perf_counter()
        future = client.scatter(scene, broadcast=True, hash=False)
        seconds = time.perf_counter() - start
        yield dict(case="plan", impl=f"scatter_{n}^3_to_2_workers", bytes=scene.absorption.nbytes, seconds=seconds,
                   bytes_per_s_per_worker=2 * scene.absorption.nbytes / seconds)
        del future
        (remote,) = client.scatter([fixed])
        start = time.perf_counter()
        remote.result()
        seconds = time.perf_counter() - start
        yield dict(case="plan", impl=f"gather_sum_{n}^3", bytes=fixed["fixed"].nbytes, seconds=seconds,
                   bytes_per_s=fixed["fixed"].nbytes / seconds)
    finally:
        client.close()
        cluster.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the same case (it already runs in about a minute)")
    parser.add_argument("--plan", action="store_true", help="the measured inputs of docs/distributed.md instead")
    args = parser.parse_args(argv)
    from warp_mas.quiet import quiet_warp

    quiet_warp()
    for row in (plan_rows() if args.plan else run(args.quick)):
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
