"""The blackboard: the shared repository the rays write into (paper, section 3.2).

On the device it is one record per light and cell (``warp_mas.kernels.records``): the sum of
the transmittances of the rays (or sub-cell samples) recorded there, and their count. Bresenham
rays scatter into it, so their sums are fixed-point integers (``value * 2**40``): independent of
the order rays arrive in (the same result on every run, on every device), and the incremental
updater can take a ray back out exactly. Exact mode gathers (each entry is written once), so its
records are float64 (``floating=True``): no floor on deep shadows.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import host_buffers
from .kernels.records import FIXED_BITS, vec4d, vec4l

FIXED_SCALE = float(2**FIXED_BITS)


def zeros_records(shape: tuple[int, int], device, floating: bool = False, *, zeroed: bool = True,
                  threads: int = 1) -> wp.array:
    """A zeroed records array (float64 records with ``floating``, else fixed-point int64;
    uninitialised with ``zeroed=False``). On the CPU it wraps a NumPy array: one that an earlier
    call used and nobody holds any more, zeroed on ``threads`` threads (``warp_mas.host_buffers``:
    no page faults), else a fresh one (``warp_mas.host_memory.zeros``, in huge pages where the
    system offers them: fresh pages are zero already, so no pass writes them before the rays
    do; a 134 MB blackboard in ``np.zeros`` pages cost 22 ms to allocate, zero and touch, 80 ms
    with ``wp.zeros``). The Warp array keeps the NumPy buffer alive."""
    dtype, np_dtype = (vec4d, np.float64) if floating else (vec4l, np.int64)
    if device.is_cpu:
        host = host_buffers.take(tuple(shape) + (4,), np_dtype, zero=zeroed, threads=threads)
        return wp.array(host, dtype=dtype, device=device, copy=False)
    if not zeroed:
        return wp.empty(shape, dtype=dtype, device=device)
    return wp.zeros(shape, dtype=dtype, device=device)


class Blackboard:
    """Per-light, per-cell ray data on a Warp device.

    Parameters
    ----------
    n_lights : int
    grid : tuple of int
        ``(ny, nx)`` or ``(nz, ny, nx)``.
    device : str or warp.context.Device
    floating : bool, optional
        float64 records (exact mode) instead of fixed-point int64 ones (Bresenham).
    zeroed : bool, optional
        Start from zero records (default). False leaves them uninitialised: for a cast that
        writes every record (exact mode over every cell).
    threads : int, optional
        CPU threads that zero the records (default 1).
    """

    def __init__(self, n_lights: int, grid: tuple[int, ...], device, floating: bool = False, *, zeroed: bool = True,
                 threads: int = 1):
        self.grid = tuple(int(n) for n in grid)
        self.n_lights = int(n_lights)
        self.n_cells = int(np.prod(self.grid))
        self.device = wp.get_device(device)
        from .memory import require

        require(self.n_lights * self.n_cells * 4 * 8, f"a blackboard of {self.n_lights} light(s) x {self.n_cells} cells",
                "use fewer lights or a smaller grid (propagate(..., per_light=False) works in batches)",
                device=self.device)
        self.floating = bool(floating)
        #: ``(n_lights, n_cells)`` records ``(r, g, b, count)``: int64 with sums scaled by
        #: ``2**40``, or float64 (``floating``).
        self.threads = int(threads)
        self.records = zeros_records((self.n_lights, self.n_cells), self.device, self.floating, zeroed=zeroed,
                                     threads=self.threads)

    def __repr__(self) -> str:
        from .describe import nbytes_text, plural, shape_text

        return (f"Blackboard({plural(self.n_lights, 'light')} x {shape_text(self.grid)} cells, "
                f"on {self.device}, {nbytes_text(self.nbytes)})")

    def zero(self):
        """Set every record to zero (on the CPU in slices on the blackboard's threads)."""
        host = self.records.numpy() if self.device.is_cpu else None
        if host is not None and host.flags.c_contiguous:
            host_buffers.fill_zero(host, self.threads)
        else:
            self.records.zero_()

    @property
    def nbytes(self) -> int:
        """Device memory held, in bytes."""
        return self.n_lights * self.n_cells * 4 * 8

    @property
    def transmittance_sum(self) -> np.ndarray:
        """Sum of recorded transmittances, float64, shape ``(n_lights,) + grid + (3,)``."""
        sums = self.records.numpy()[..., :3].reshape((self.n_lights,) + self.grid + (3,))
        if self.floating:
            return sums.astype(np.float64)
        return sums.astype(np.float64) / FIXED_SCALE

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
