"""Memory estimates, checked before allocating: a request that cannot fit is refused with an
error that names the setting behind it and the way out, instead of a ``MemoryError`` (or the
system killing the process) part way through.

Every caller goes through :func:`require`:

    require(propagation_bytes(n_cells, n_lights), "propagate: the blackboard of 4000 lights",
            "pass per_light=False, or use fewer lights", device=device)

What is available: on a CUDA device its free memory; on the CPU the host's available memory
(``MemAvailable`` in ``/proc/meminfo`` on Linux, else free physical pages). The environment
variable ``WARP_MAS_MEMORY_LIMIT`` (bytes, or with a ``K``, ``M``, ``G`` or ``T`` suffix) caps
it, e.g. to leave room for other programs on a shared machine.
"""

from __future__ import annotations

import math
import os
import sys

__all__ = ["InsufficientMemoryError", "available_bytes", "device_is_cpu", "require", "format_bytes", "ENV_LIMIT",
           "propagation_bytes", "BYTES_PER_CELL_LIGHT", "BYTES_PER_CELL"]

#: Environment variable that caps the memory warp-mas plans to use.
ENV_LIMIT = "WARP_MAS_MEMORY_LIMIT"

#: Per light and cell, ``propagate(per_light=True)``: a blackboard record (4 x int64), the
#: light's hard shading (3 x float32) and the int64 ray count read back for the statistics.
#: Measured peaks (128**3 grid, CPU, ``ru_maxrss``): 67 B per cell with one light, 235 with 4.
BYTES_PER_CELL_LIGHT = 4 * 8 + 3 * 4 + 8

#: Per cell whatever the lights: the device grid the rays read (the absorption itself for
#: Bresenham, its extinction for exact mode; float32 RGB), the combined shading, and room for
#: the ray targets and brick marks.
BYTES_PER_CELL = 3 * 4 + 3 * 4 + 12

_SUFFIXES = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


class InsufficientMemoryError(MemoryError, ValueError):
    """A request estimated not to fit in the memory available; both a ``MemoryError`` and a
    ``ValueError`` (it is refused before anything is allocated). ``needed`` and ``available``
    are in bytes."""

    def __init__(self, message: str, needed: int, available: int):
        super().__init__(message)
        self.needed, self.available = int(needed), int(available)


def format_bytes(n: float) -> str:
    """``1536`` -> ``"1.5 KiB"``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} EiB"  # pragma: no cover


def _env_limit() -> int | None:
    text = os.environ.get(ENV_LIMIT, "").strip()
    if not text:
        return None
    number, suffix = text, ""
    if text[-1].upper() in "KMGT":
        number, suffix = text[:-1], text[-1].upper()
    try:
        value = float(number) * _SUFFIXES[suffix]
    except ValueError:
        raise ValueError(f"{ENV_LIMIT} must be a number of bytes (optionally with K, M, G or T), got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{ENV_LIMIT} must be > 0, got {text!r}")
    return int(value)


def _host_available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _device_available(device) -> int | None:
    """Free memory of a CUDA device; None for the CPU (or when Warp is not loaded yet and no
    device is named, since the default device is then the CPU or decided by Warp later)."""
    if device is None and "warp" not in sys.modules:
        return None
    if isinstance(device, str) and device.startswith("cpu"):
        return None
    import warp as wp

    from .quiet import init_warp

    init_warp(device)  # asking Warp for a device starts it: without the CUDA driver notice on a CPU
    try:
        dev = wp.get_device(device)
    except (ValueError, RuntimeError):
        available = ", ".join(str(d) for d in wp.get_devices())
        raise ValueError(f"device {device!r} is not available on this machine; devices: {available}") from None
    if dev.is_cpu:
        return None
    return int(dev.free_memory)


def _capped(found: int | None) -> int | None:
    limit = _env_limit()
    if limit is not None:
        return limit if found is None else min(found, limit)
    return found


def device_is_cpu(device=None) -> bool:
    """Whether ``device`` (default: Warp's default) allocates in host memory."""
    return _device_available(device) is None


def available_bytes(device=None) -> int | None:
    """Bytes a new allocation on ``device`` may use (None when unknown: nothing is refused)."""
    found = _device_available(device)
    return _capped(found if found is not None else _host_available())


def require(needed: int, what: str, remedy: str, *, device=None, host: bool = False) -> int:
    """Raise :class:`InsufficientMemoryError` when ``needed`` bytes do not fit.

    Parameters
    ----------
    needed : int
        The estimate, in bytes.
    what : str
        The setting that asks for it, e.g. ``"Camera.size = (100000, 100000)"``.
    remedy : str
        The way out, e.g. ``"use a smaller Camera.size"``.
    device : optional
        The Warp device that allocates (default Warp's default; the CPU uses host memory).
    host : bool, optional
        Check host memory whatever the device (for NumPy arrays).

    Returns
    -------
    int
        ``needed``.
    """
    on_device = None if host else _device_available(device)
    available = _capped(on_device if on_device is not None else _host_available())
    if available is not None and needed > available:
        where = "on the host" if on_device is None else f"on {device}"
        raise InsufficientMemoryError(
            f"{what} needs about {format_bytes(needed)}, more than the {format_bytes(available)} available "
            f"{where}; {remedy}", needed, available)
    return int(needed)


def propagation_bytes(n_cells: int, n_lights: int, per_light: bool = True, batch_bytes: int = 1 << 30) -> int:
    """Estimated peak memory of ``propagate``: per-light records and shadings for every light
    (``per_light=True``) or for one batch that fits ``batch_bytes`` (``per_light=False``), plus
    the grids shared by every light."""
    n_cells, n_lights = int(n_cells), int(n_lights)
    if per_light:
        lights = n_lights
    else:
        lights = max(1, min(n_lights, batch_bytes // max(1, n_cells * BYTES_PER_CELL_LIGHT)))
    return lights * n_cells * BYTES_PER_CELL_LIGHT + n_cells * BYTES_PER_CELL + (0 if per_light else 12 * n_cells)
