"""warp-mas benchmarks: implementations side by side in one run, one JSON object per line.

    python benchmarks/run.py --quick          # a few minutes on a 2-core CPU machine
    python benchmarks/run.py                  # every case, 256^3 included
    python benchmarks/run.py --only propagate # one group: propagate, breakdown, 3d, gradients,
                                              # incremental, render, startup, distributed,
                                              # interreflection, threads
    WARP_MAS_THREADS=N python benchmarks/run.py --only threads  # 1 and N CPU threads side by side

Every Warp row runs with the default thread count (``WARP_MAS_THREADS``, else every CPU this
process may use) unless it says ``threads``.

Propagation rows: ``case``, ``impl`` (reference, numpy, warp-cpu, warp-cuda where a GPU exists;
``warp-cpu`` is the whole ``wm.propagate`` with shading and copies back, ``warp-cpu-blackboard``
the propagation step alone, as the reference and NumPy rows measure it),
``grid``, ``lights``, ``method``, ``seconds`` (best of a few runs, after compilation), ``steps``
(cells visited by all rays), ``steps_per_s``. Ratio rows (``"impl": "ratio"``) compare two
implementations measured in this same run; ``target`` is the issue's goal.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import warp as wp  # noqa: E402

from warp_mas.quiet import quiet_warp  # noqa: E402

quiet_warp()

import warp_mas as wm  # noqa: E402
from warp_mas.numpy_baseline import bresenham_blackboard  # noqa: E402
from warp_mas.reference import reference_propagate  # noqa: E402

from common import best_of, medium_3d, room_2d  # noqa: E402


def emit(row: dict):
    print(json.dumps(row), flush=True)


def warp_impls():
    impls = [("warp-cpu", "cpu")]
    if wp.is_cuda_available():
        impls.append(("warp-cuda", "cuda:0"))
    return impls


def propagate_rows(scene: wm.Scene, case: str, method: str, repeats: int, extra_impls=(), per_light=True):
    rows = []
    for impl, device in warp_impls():
        def run():
            result = wm.propagate(scene, method=method, device=device, per_light=per_light)
            wp.synchronize()
            return result

        if repeats > 1:
            run()  # compile and warm up (kernels are compiled by the earlier, smaller cases anyway)
        seconds, res = best_of(run, repeats)
        rows.append(dict(case=case, impl=impl, grid=list(scene.shape), lights=len(scene.lights), method=method,
                         per_light=per_light, seconds=seconds, steps=res.stats["work"],
                         steps_per_s=res.stats["work"] / seconds))
    for impl, fn in extra_impls:
        seconds, steps = best_of(fn, 1)
        rows.append(dict(case=case, impl=impl, grid=list(scene.shape), lights=len(scene.lights), method=method,
                         seconds=seconds, steps=steps, steps_per_s=steps / seconds))
    for row in rows:
        emit(row)
    return {row["impl"]: row for row in rows}


def blackboard_rows(scene: wm.Scene, case: str, repeats: int):
    """The propagation step alone, as the NumPy baseline measures it: upload, blackboard, rays
    (no shading reduction, no per-light result arrays, no copies back)."""
    from warp_mas.blackboard import Blackboard
    from warp_mas.device_scene import DeviceScene
    from warp_mas.propagate import cast

    rows = {}
    for impl, device in warp_impls():
        def run():
            dscene = DeviceScene(scene, device)
            board = Blackboard(dscene.n_lights, dscene.grid, dscene.device)
            cast(dscene, board, "bresenham", 1)
            wp.synchronize_device(dscene.device)
            return board

        run()
        seconds, board = best_of(run, repeats)
        steps = int(board.ray_count.sum())
        row = dict(case=case, impl=f"{impl}-blackboard", grid=list(scene.shape), lights=len(scene.lights),
                   method="bresenham", seconds=seconds, steps=steps, steps_per_s=steps / seconds)
        emit(row)
        rows[row["impl"]] = row
    return rows


def ratio(case: str, fast: dict, slow: dict, target: str, key="steps_per_s"):
    emit(dict(case=case, impl="ratio", of=f"{fast['impl']}/{slow['impl']}", metric=key,
              value=fast[key] / slow[key] if key == "steps_per_s" else slow[key] / fast[key], target=target))


def bench_propagate(quick: bool):
    ref_n = 256 if quick else 512
    # the reference agents: steps per second are measured on their own (smaller in --quick) grid
    ref_scene = room_2d(ref_n, 1)
    ref_seconds, ref = best_of(lambda: reference_propagate(ref_scene), 1)
    ref_row = dict(case=f"2d_{ref_n}_1light", impl="reference", grid=[ref_n, ref_n], lights=1, method="bresenham",
                   seconds=ref_seconds, steps=ref.steps, steps_per_s=ref.steps / ref_seconds)
    emit(ref_row)

    scene = room_2d(512, 1)
    numpy_fn = ("numpy", lambda: bresenham_blackboard(scene.absorption, scene.light_positions, np.float32)[2])
    rows = propagate_rows(scene, "2d_512_1light", "bresenham", 5, [numpy_fn])
    rows.update(blackboard_rows(scene, "2d_512_1light", 5))
    ratio("2d_512_1light", rows["warp-cpu"], ref_row, ">= 1000")
    ratio("2d_512_1light", rows["warp-cpu-blackboard"], ref_row, ">= 1000")
    ratio("2d_512_1light", rows["warp-cpu"], rows["numpy"], ">= 10")
    ratio("2d_512_1light", rows["warp-cpu-blackboard"], rows["numpy"], ">= 10")

    scene16 = room_2d(512, 16)
    numpy16 = ("numpy", lambda: bresenham_blackboard(scene16.absorption, scene16.light_positions, np.float32)[2])
    rows16 = propagate_rows(scene16, "2d_512_16lights", "bresenham", 3, [numpy16])
    rows16.update(blackboard_rows(scene16, "2d_512_16lights", 3))
    ratio("2d_512_16lights", rows16["warp-cpu"], rows16["numpy"], ">= 10")
    ratio("2d_512_16lights", rows16["warp-cpu-blackboard"], rows16["numpy"], ">= 10")

    big = room_2d(1024, 1)
    rows_big = propagate_rows(big, "2d_1024_1light", "bresenham", 5)
    emit(dict(case="2d_1024_1light", impl="check", metric="warp-cpu seconds", value=rows_big["warp-cpu"]["seconds"],
              target="< 0.1"))
    propagate_rows(room_2d(512, 1), "2d_512_1light", "exact", 3)


def bench_3d(quick: bool):
    sizes = (64, 128) if quick else (64, 128, 256)
    for n in sizes:
        for n_lights in (1, 16):
            methods = ("bresenham",) if quick and n == 128 and n_lights == 16 else ("bresenham", "exact")
            scene = medium_3d(n, n_lights)
            for method in methods:
                # 16 lights at 256^3 would hold a 8.6 GB blackboard: keep the combined shading only
                per_light = not (n == 256 and n_lights == 16)
                rows = propagate_rows(scene, f"3d_{n}_{n_lights}lights", method, {64: 3, 128: 2}.get(n, 1),
                                      per_light=per_light)
                if n == 128 and n_lights == 1:
                    emit(dict(case=f"3d_128_1light_{method}", impl="check", metric="warp-cpu seconds",
                              value=rows["warp-cpu"]["seconds"], target="< 1"))
    # exact mode's accuracy beside Bresenham's: error against the analytic Beer-Lambert answer
    n = 64
    a = np.full((n, n, n, 3), 0.05, np.float32)
    light = (n - 3.3, n / 2 + 0.2, n / 2 - 0.4)
    scene = wm.Scene(a, [wm.PointLight(light)])
    centres = np.stack(np.meshgrid(*[np.arange(n) + 0.5] * 3, indexing="ij"), -1)
    truth = 0.95 ** np.linalg.norm(centres - np.array(light), axis=-1)
    for method in ("bresenham", "exact"):
        res = wm.propagate(scene, method=method, device="cpu")
        err = np.abs(res.shading[..., 0] / truth - 1)
        seconds, _ = best_of(lambda: wm.propagate(scene, method=method, device="cpu"), 3)
        emit(dict(case="3d_64_uniform_accuracy", impl="warp-cpu", method=method, grid=[n] * 3, lights=1,
                  mean_rel_error=float(err.mean()), max_rel_error=float(err.max()), seconds=seconds,
                  ns_per_voxel=seconds / n**3 * 1e9))


def bench_breakdown(quick: bool):
    """Where one ``wm.propagate`` of the 512^2 room spends its time, stage by stage (best of 20)."""
    from warp_mas.blackboard import Blackboard
    from warp_mas.device_scene import DeviceScene
    from warp_mas.propagate import cast, shade

    scene = room_2d(512, 1)
    for impl, device in warp_impls():
        wm.propagate(scene, device=device)
        dscene = DeviceScene(scene, device)
        board = Blackboard(1, dscene.grid, dscene.device)
        outputs = shade(dscene, board, "mean")
        stages = {
            "upload (DeviceScene, absorption, ray targets)": lambda: (lambda d: (d.absorption, d.all_rays))(
                DeviceScene(scene, device)),
            "blackboard allocation": lambda: Blackboard(1, dscene.grid, dscene.device),
            "rays (zero + deposit kernel)": lambda: (board.zero(), cast(dscene, board, "bresenham", 1)),
            "shading kernel": lambda: shade(dscene, board, "mean", *outputs),
            "whole propagate": lambda: wm.propagate(scene, device=device),
        }
        for stage, fn in stages.items():
            seconds, _ = best_of(lambda: (fn(), wp.synchronize()), 20)
            emit(dict(case="breakdown_2d_512_1light", impl=impl, stage=stage, seconds=seconds))


def bench_module(name: str, quick: bool):
    import importlib

    try:
        module = importlib.import_module(name)
    except ImportError as exc:
        emit(dict(case=name, impl="skipped", reason=str(exc)))
        return
    for row in module.run(quick=quick, device="cpu"):
        emit(row)


GROUPS = {
    "propagate": bench_propagate,
    "breakdown": bench_breakdown,
    "3d": bench_3d,
    "gradients": lambda quick: bench_module("bench_gradients", quick),
    "incremental": lambda quick: bench_module("bench_incremental", quick),
    "render": lambda quick: bench_module("bench_render", quick),
    "startup": lambda quick: bench_module("bench_startup", quick),
    "distributed": lambda quick: bench_module("bench_distributed", quick),
    "interreflection": lambda quick: bench_module("bench_interreflection", quick),
    "threads": lambda quick: bench_module("bench_threads", quick),
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smaller cases, under about two minutes")
    parser.add_argument("--only", choices=sorted(GROUPS), action="append", help="run only these groups")
    args = parser.parse_args(argv)
    for name in args.only or list(GROUPS):
        GROUPS[name](args.quick)


if __name__ == "__main__":
    main()
