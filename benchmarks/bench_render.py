"""Benchmark: camera views of a 3D scene (``warp_mas.render``).

A 128^3 scene (opaque floor and boxes, a fog sphere, a tinted glass wall, two lights) is
propagated once; then a 512 x 512 view from the default camera is timed after a warm-up
render (compilation excluded), best of ``repeats``:

* ``render_view``: the whole call (validation, uploads of absorption and shading, kernel,
  copy back);
* ``kernel``: ``ViewRenderer.launch`` alone, with everything already on the device
  (``wp.synchronize_device`` included);
* ``kernel_close``: the same kernel from a camera close to the scene, where most rays cross
  the grid (more DDA steps per pixel).

Usage::

    python benchmarks/bench_render.py [--quick] [--device cpu]
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

import warp_mas as wm
from warp_mas.render import Camera, ViewRenderer, render_view

from common import best_of


def make_scene(n: int) -> wm.Scene:
    """An ``n^3`` test scene; every object scales with ``n``."""
    a = np.zeros((n, n, n, 3), np.float32)
    s = n / 48.0
    a[: max(1, int(2 * s))] = 1.0                                                   # floor
    a[int(2 * s):int(14 * s), int(10 * s):int(24 * s), int(10 * s):int(24 * s)] = 1.0  # box
    a[int(2 * s):int(26 * s), int(36 * s):int(42 * s), int(36 * s):int(42 * s)] = 1.0  # pillar
    z, y, x = np.ogrid[:n, :n, :n]
    z, y, x = z + 0.5, y + 0.5, x + 0.5
    fog = (z - 12 * s) ** 2 + (y - 34 * s) ** 2 + (x - 14 * s) ** 2 < (9 * s) ** 2
    a[fog] = (0.3, 0.1, 0.05)                                                        # fog sphere
    a[int(2 * s):int(20 * s), int(30 * s):int(34 * s), int(26 * s):int(34 * s)] = (0.05, 0.6, 0.6)  # glass
    lights = [wm.PointLight(position=(40.5 * s, 20.0 * s, 34.0 * s)),
              wm.PointLight(position=(40.5 * s, 24.0 * s, 36.0 * s), color=(1.0, 0.9, 0.8))]
    return wm.Scene(absorption=a, lights=lights, name=f"bench_render_{n}")


def run(quick: bool = False, device: str = "cpu") -> list[dict]:
    """Time the render; ``quick`` uses a 64^3 scene, a 128 x 128 image and fewer repeats."""
    n, size, repeats = (64, (128, 128), 2) if quick else (128, (512, 512), 3)
    scene = make_scene(n)
    result = wm.propagate(scene, "bresenham", device=device)
    camera = Camera.from_scene(scene).replace(size=size)
    close = Camera(position=(0.75 * n, -0.15 * n, 0.2 * n), look_at=(0.2 * n, 0.5 * n, 0.5 * n), fov_deg=60.0,
                   size=size)
    grid = "x".join(str(v) for v in scene.shape)
    image_label = f"{size[0]}x{size[1]}"
    rows = []

    render_view(scene, result, camera, device=device)  # compile / load the kernel
    seconds, _ = best_of(lambda: render_view(scene, result, camera, device=device), repeats)
    rows.append(dict(case="render_view", impl="warp", grid=grid, image=image_label, seconds=seconds,
                     device=str(device), repeats=repeats))

    renderer = ViewRenderer(scene, result, device=device)
    image = wp.empty(size, dtype=wp.vec3, device=device)
    for case, cam in (("kernel", camera), ("kernel_close", close)):
        def launch(cam=cam):
            renderer.launch(cam, image)
            wp.synchronize_device(device)

        launch()
        seconds, _ = best_of(launch, repeats)
        rows.append(dict(case=case, impl="warp", grid=grid, image=image_label, seconds=seconds,
                         device=str(device), repeats=repeats))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small scene and image")
    parser.add_argument("--device", default="cpu", help="Warp device (cpu, cuda:0)")
    args = parser.parse_args(argv)
    for row in run(args.quick, args.device):
        print(f"{row['case']:>13} {row['impl']:>5} grid {row['grid']:>11} image {row['image']:>7} "
              f"{row['seconds'] * 1e3:9.1f} ms  ({row['device']}, best of {row['repeats']})")


if __name__ == "__main__":
    main()
