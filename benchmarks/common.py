"""What the benchmark scripts share: best-of timing, the 2D room and the 3D medium scenes."""

from __future__ import annotations

import time

import numpy as np

import warp_mas as wm


def best_of(fn, repeats: int) -> tuple[float, object]:
    """The shortest of ``repeats`` wall-clock timings of ``fn()`` (other load only adds time),
    and the value of the last call."""
    best, out = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def room_2d(n: int, n_lights: int, *, haze: bool = False, light_offset: float = 0.0) -> wm.Scene:
    """A 2D room: floor, a few opaque boxes, a semi-opaque tinted pane, lights near the ceiling;
    ``haze`` adds a faint semi-opaque band (gradients then reach most cells)."""
    a = np.zeros((n, n, 3), np.float32)
    a[int(0.9 * n):, :] = 1.0
    a[int(0.6 * n):int(0.9 * n), int(0.2 * n):int(0.3 * n)] = 1.0
    a[int(0.5 * n):int(0.55 * n), int(0.45 * n):int(0.75 * n)] = (0.05, 0.6, 0.3)
    a[int(0.3 * n):int(0.4 * n), int(0.6 * n):int(0.65 * n)] = 1.0
    if haze:
        a[int(0.15 * n):int(0.2 * n), int(0.05 * n):int(0.95 * n)] = (0.01, 0.02, 0.03)
    xs = np.linspace(0.3 * n, 0.7 * n, n_lights) if n_lights > 1 else [0.5 * n]
    lights = [wm.PointLight((0.05 * n + light_offset, float(x) + light_offset)) for x in xs]
    return wm.Scene(a, lights, name=f"room2d_{n}")


def medium_3d(n: int, n_lights: int) -> wm.Scene:
    """A 3D room with an opaque floor and box and a semi-opaque coloured sphere of glass."""
    a = np.zeros((n, n, n, 3), np.float32)
    a[: max(1, n // 16)] = 1.0  # floor (z is up)
    a[n // 16: n // 3, n // 5: n // 3, n // 5: n // 3] = 1.0
    z, y, x = np.meshgrid(*[np.arange(n) + 0.5] * 3, indexing="ij")
    ball = (z - 0.45 * n) ** 2 + (y - 0.6 * n) ** 2 + (x - 0.55 * n) ** 2 < (0.2 * n) ** 2
    a[ball] = (0.02, 0.08, 0.2)
    xs = np.linspace(0.3 * n, 0.7 * n, int(np.ceil(np.sqrt(n_lights))))
    lights = [wm.PointLight((0.92 * n, float(yy), float(xx))) for yy in xs for xx in xs][:n_lights]
    return wm.Scene(a, lights, name=f"medium3d_{n}")
