"""Benchmark: the hand-written backward pass against its forward pass (``warp_mas.gradients``).

For a 2D 512^2 room and a 3D 64^3 medium, both methods: the forward pass of the
differentiable engine (absorption -> shading, everything on the device) and its backward pass
(a dense random cotangent -> gradients of the absorption and of the lights' radiance, and in
one more exact row of the light positions too: ``wrt``), each
timed after a warm-up run (compilation excluded), best of ``repeats``, device synchronised.
``ratio`` = backward / forward; the issue's target is at most 3.

Usage::

    python benchmarks/bench_gradients.py [--quick] [--device cpu]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

import warp_mas as wm
from warp_mas.gradients import DifferentiablePropagation

from common import best_of, room_2d


def medium_3d(n: int, n_lights: int) -> wm.Scene:
    """Opaque floor and box, a semi-opaque coloured glass ball; lights under the ceiling."""
    a = np.zeros((n, n, n, 3), np.float32)
    a[: max(1, n // 16)] = 1.0
    a[n // 16: n // 3, n // 5: n // 3, n // 5: n // 3] = 1.0
    z, y, x = np.meshgrid(*[np.arange(n) + 0.5] * 3, indexing="ij")
    ball = (z - 0.45 * n) ** 2 + (y - 0.6 * n) ** 2 + (x - 0.55 * n) ** 2 < (0.2 * n) ** 2
    a[ball] = (0.02, 0.08, 0.2)
    side = int(np.ceil(np.sqrt(n_lights)))
    ys = np.linspace(0.3 * n, 0.7 * n, side) if side > 1 else [0.5 * n]
    lights = [wm.PointLight((0.92 * n, float(yy) + 0.25, float(xx) + 0.25)) for yy in ys for xx in ys][:n_lights]
    return wm.Scene(a, lights, name=f"medium3d_{n}")


def time_case(scene: wm.Scene, case: str, method: str, device: str, repeats: int, position: bool = False) -> dict:
    engine = DifferentiablePropagation(scene, method, device=device)
    dev, n, nl = engine.device, engine.n_cells, engine.n_lights
    absorption = engine.absorption_array()
    cot = np.random.default_rng(0).normal(size=(n, 3)).astype(np.float32)
    shading_grad = wp.array(cot, dtype=wp.vec3, device=dev)
    absorption_grad = wp.zeros(n, dtype=wp.vec3, device=dev)
    radiance_grad = wp.zeros(nl, dtype=wp.vec3, device=dev)

    def forward():
        state = engine.forward(absorption)
        wp.synchronize_device(dev)
        return state

    def backward(state):
        engine.backward(state, shading_grad, absorption_grad=absorption_grad, radiance_grad=radiance_grad,
                        want_position=position)
        wp.synchronize_device(dev)

    state = forward()  # compile and warm up
    backward(state)
    forward_s, state = best_of(forward, repeats)
    backward_s, _ = best_of(lambda: backward(state), repeats)
    impl = "warp-cpu" if wp.get_device(device).is_cpu else "warp-cuda"
    wrt = "absorption,radiance" + (",position" if position else "")
    return dict(case=case, impl=impl, method=method, wrt=wrt, grid=list(scene.shape), lights=nl, forward_s=forward_s,
                backward_s=backward_s, ratio=backward_s / forward_s, target="ratio <= 3")


def run(quick: bool = False, device: str = "cpu") -> list[dict]:
    """Rows for 2D 512^2 and 3D 64^3, both methods; ``quick``: one light and fewer repeats."""
    n_lights, repeats = (1, 2) if quick else (4, 3)
    rows = []
    for scene, case in ((room_2d(512, n_lights, haze=True, light_offset=0.25), f"grad_2d_512_{n_lights}light"),
                        (medium_3d(64, n_lights), f"grad_3d_64_{n_lights}light")):
        for method in ("bresenham", "exact"):
            rows.append(time_case(scene, case, method, device, repeats))
        rows.append(time_case(scene, case, "exact", device, repeats, position=True))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)
    for row in run(quick=args.quick, device=args.device):
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
