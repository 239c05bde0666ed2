"""Benchmark: diffuse interreflection (``propagate(..., bounces=N)``).

* ``cornell64``: a voxel Cornell box (the layout of ``scenes/cornell_box.toml``, one-cell
  walls, built at 64^3 by ``tests/test_mitsuba.cornell``), one light, bounces = 2, the whole ``wm.propagate`` (direct light,
  face tree, transports, copies back); target under 10 s on the 2-core CPU. The default picks
  the face tree there (``stats["cluster_theta"]``); a row with theta 0.5 shows the next trade.
* ``growth_grid`` / ``growth_bounces``: seconds as the Cornell box grows (16^3 .. 64^3, 1
  bounce) and as bounces grow (32^3), for the reference (every face on its own, theta 0, only
  where it takes under a minute) and the face tree (theta 0.3).
* ``mitsuba_equal_error``: Mitsuba 3 (``scalar_rgb``, in this process) on the 16^3 and 32^3
  Cornell boxes of ``tests/test_mitsuba.py``: our error (reference discretisation) against a
  high-sample Mitsuba estimate at the probes; Mitsuba's noise measured from two seeds at a
  base sample count; the samples (and seconds) Mitsuba needs for a noise equal to our error,
  per probe, and for every cell of the grid; and the ratio to our time for the whole grid.

The machine is shared with other jobs: timings are noisy; ratios come from one run.

Usage::

    python benchmarks/bench_interreflection.py [--quick] [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import warp as wp

import warp_mas as wm

from common import best_of

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)


def cornell(n: int) -> wm.Scene:
    """The Cornell box of ``tests/test_mitsuba.py`` (the scene file's layout) at ``n^3`` cells:
    one-cell walls, two blocks scaled with ``n``, one light."""
    from tests.test_mitsuba import cornell as build

    return build(n)


def timed(scene, bounces, theta, device, repeats=1):
    def run():
        r = wm.propagate(scene, method="exact", bounces=bounces, cluster_theta=theta, device=device)
        wp.synchronize()
        return r

    return best_of(run, repeats)


def run(quick: bool = False, device: str = "cpu"):
    # warm-up: compile every kernel once
    timed(cornell(8), 1, 0.3, device)
    scene = cornell(64)
    for theta in (None, 0.5):
        seconds, r = timed(scene, 2, theta, device)
        yield dict(case="cornell64_bounces2", impl=f"warp-{device}", grid=[64] * 3, lights=1, bounces=2,
                   cluster_theta=r.stats["cluster_theta"], seconds=seconds, target="< 10 s")
    sizes = (16, 24, 32) if quick else (16, 24, 32, 48, 64)
    for n in sizes:
        for theta in (0.0, 0.3):
            if theta == 0.0 and n > 32:
                continue
            seconds, r = timed(cornell(n), 1, theta, device)
            yield dict(case="growth_grid", impl=f"warp-{device}", grid=[n] * 3, bounces=1, cluster_theta=theta,
                       seconds=seconds)
    for bounces in (1, 2, 3, 4):
        seconds, r = timed(cornell(32), bounces, 0.3, device)
        yield dict(case="growth_bounces", impl=f"warp-{device}", grid=[32] * 3, bounces=bounces, cluster_theta=0.3,
                   seconds=seconds)
    yield from mitsuba_rows(quick, device)


def mitsuba_rows(quick: bool, device: str):
    try:
        import mitsuba  # noqa: F401
    except ImportError as exc:
        yield dict(case="mitsuba_equal_error", impl="skipped", reason=str(exc))
        return
    from tests.mitsuba_voxels import MitsubaProbes
    from tests.test_mitsuba import CORNELL_CELLS

    for n in ((16,) if quick else (16, 24)):
        scene = cornell(n)
        cells = [tuple(int(c * n // 16) for c in cell) for cell in CORNELL_CELLS]
        cells = [c for c in cells if scene.absorption[c].max() == 0]
        ours_s, ours = timed(scene, 2, 0.0, device)
        light = scene.lights[0]
        mts = MitsubaProbes(scene.absorption, scene.albedo, light.position, light.intensity,
                            fluence_points=[np.array(c) + 0.5 for c in cells], max_depth=3, variant="scalar_rgb")
        reference, _ = mts.measure(1 << 18, seed=11)
        ref = reference[:, 0]
        mine = np.array([ours.indirect_shading[c][0] for c in cells])
        our_error = float(np.sqrt(np.mean((mine / ref - 1) ** 2)))
        base = 1 << 12
        a, t_a = mts.measure(base, seed=1)
        b, t_b = mts.measure(base, seed=2)
        noise = float(np.sqrt(np.mean(((a[:, 0] - b[:, 0]) / ref) ** 2 / 2)))
        spp_equal = base * (noise / max(our_error, 1e-6)) ** 2
        per_probe = (t_a + t_b) / 2 / len(cells) / base
        n_open = int((scene.absorption.max(axis=-1) == 0).sum())
        mitsuba_grid = per_probe * spp_equal * n_open
        yield dict(case="mitsuba_equal_error", grid=[n] * 3, bounces=2, probes=len(cells),
                   our_rms_error_vs_mitsuba=our_error, mitsuba_noise_at_base=noise, base_spp=base,
                   mitsuba_spp_for_equal_error=spp_equal, mitsuba_seconds_per_probe=per_probe * spp_equal,
                   mitsuba_seconds_every_cell=mitsuba_grid, warp_seconds_every_cell=ours_s,
                   ratio_mitsuba_over_warp=mitsuba_grid / ours_s, mitsuba_variant="scalar_rgb")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    for row in run(quick=args.quick, device=args.device):
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    sys.path.insert(0, ROOT)
    from warp_mas.quiet import quiet_warp

    quiet_warp()
    main()
