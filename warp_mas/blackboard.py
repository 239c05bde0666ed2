"""The blackboard: the shared repository the rays write into (paper, section 3.2).

On the device it is one record per light and cell (``warp_mas.kernels.records``): the sum of
the transmittances of the rays (or sub-cell samples) recorded there, as fixed-point integers
(``value * 2**40``), and their count. Fixed point makes the sums independent of the order rays
arrive in (the same result on every run, on every device) and lets the incremental updater
take a ray back out exactly.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import host_buffers
from .kernels.records import vec4l

FIXED_SCALE = float(2**40)


def zeros_records(shape: tuple[int, int], device) -> wp.array:
    """A zeroed records array. On the CPU it wraps a NumPy array: one that an earlier call
    used and nobody holds any more, zeroed (``warp_mas.host_buffers``: no page faults), else
    ``np.zeros`` (calloc: fresh pages are zero already, so no pass writes them before the rays
    do; a 134 MB blackboard then costs 22 ms to allocate, zero and touch instead of 80 ms with
    ``wp.zeros``). The Warp array keeps the NumPy buffer alive."""
    if device.is_cpu:
        host = host_buffers.take(tuple(shape) + (4,), np.int64, zero=True)
        return wp.array(host, dtype=vec4l, device=device, copy=False)
    return wp.zeros(shape, dtype=vec4l, device=device)


class Blackboard:
    """Per-light, per-cell ray data on a Warp device.

    Parameters
    ----------
    n_lights : int
    grid : tuple of int
        ``(ny, nx)`` or ``(nz, ny, nx)``.
    device : str or warp.context.Device
    """

    def __init__(self, n_lights: int, grid: tuple[int, ...], device):
        self.grid = tuple(int(n) for n in grid)
        self.n_lights = int(n_lights)
        self.n_cells = int(np.prod(self.grid))
        self.device = wp.get_device(device)
        from .memory import require

        require(self.n_lights * self.n_cells * 4 * 8, f"a blackboard of {self.n_lights} light(s) x {self.n_cells} cells",
                "use fewer lights or a smaller grid (propagate(..., per_light=False) works in batches)",
                device=self.device)
        #: ``(n_lights, n_cells)`` records ``(r, g, b, count)``, int64, sums scaled by ``2**40``.
        self.records = zeros_records((self.n_lights, self.n_cells), self.device)

    def __repr__(self) -> str:
        from .describe import nbytes_text, plural, shape_text

        return (f"Blackboard({plural(self.n_lights, 'light')} x {shape_text(self.grid)} cells, "
                f"on {self.device}, {nbytes_text(self.nbytes)})")

    def zero(self):
        self.records.zero_()

    @property
    def nbytes(self) -> int:
        """Device memory held, in bytes."""
        return self.n_lights * self.n_cells * 4 * 8

    @property
    def transmittance_sum(self) -> np.ndarray:
        """Sum of recorded transmittances, float64, shape ``(n_lights,) + grid + (3,)``."""
        fixed = self.records.numpy()[..., :3].reshape((self.n_lights,) + self.grid + (3,))
        return fixed.astype(np.float64) / FIXED_SCALE

    def total_count(self) -> int:
        """The sum of every record's count (the work of a Bresenham pass), without copies on
        the CPU."""
        return int(self.records.numpy()[..., 3].sum(dtype=np.int64))

    @property
    def ray_count(self) -> np.ndarray:
        """Rays (Bresenham) or sub-cell samples (exact) recorded per light and cell."""
        return self.records.numpy()[..., 3].reshape((self.n_lights,) + self.grid).astype(np.int64)

    @property
    def mean_transmittance(self) -> np.ndarray:
        """Mean transmittance per light and cell; 0 where no ray arrived."""
        count = self.ray_count[..., None]
        return np.where(count > 0, self.transmittance_sum / np.maximum(count, 1), 0.0)

    def ray_color_sum(self, lights) -> np.ndarray:
        """The paper's blackboard content: the sum of the colours of the rays per cell
        (``intensity * color * transmittance``), shape ``(n_lights,) + grid + (3,)``."""
        radiance = np.array([np.multiply(l.color, l.intensity) for l in lights], dtype=np.float64)
        return self.transmittance_sum * radiance.reshape((self.n_lights,) + (1,) * len(self.grid) + (3,))
