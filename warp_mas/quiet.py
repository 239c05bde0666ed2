"""Keeping Warp quiet: its start-up banner, its per-module load lines, and the CUDA driver notice.

Warp 1.19 prints "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver ..." from C
(``fprintf(stderr, ...)``) when ``wp.init()`` runs on a machine without a GPU, whatever
``wp.config.quiet`` says. ``init_warp`` runs ``wp.init()`` with file descriptor 2 captured and
writes back everything else it printed, so real errors stay visible; the notice is kept when a
CUDA device was asked for, where it explains what goes wrong next.
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager

#: The part of Warp's driver notice that identifies the line.
DRIVER_NOTICE = "Could not find or load the NVIDIA CUDA driver"


def quiet_warp():
    """Warp's banner and module load lines off (``config.log_level`` WARNING, ``quiet``)."""
    import warp as wp

    if hasattr(wp, "LOG_WARNING") and hasattr(wp.config, "log_level"):
        wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True


def wants_cuda(device) -> bool:
    """True if ``device`` names a CUDA device (``"cuda"``, ``"cuda:1"``, a CUDA Warp device)."""
    if device is None:
        return False
    if isinstance(device, str):
        return device.strip().lower().startswith("cuda")
    return bool(getattr(device, "is_cuda", False))


def drop_lines(text: str, needle: str) -> str:
    """``text`` without the lines that contain ``needle``."""
    return "".join(line for line in text.splitlines(keepends=True) if needle not in line)


@contextmanager
def filtered_stderr(needle: str):
    """Capture file descriptor 2 (C and Python writes alike) for the ``with`` block, then write
    what was printed to ``sys.stderr``, minus the lines that contain ``needle``."""
    try:
        sys.stderr.flush()
        fd = sys.__stderr__.fileno() if sys.__stderr__ is not None else 2
        saved = os.dup(fd)
    except (AttributeError, OSError, ValueError):  # no real stderr (some embedded interpreters)
        yield
        return
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), fd)
        try:
            yield
        finally:
            try:
                sys.stderr.flush()
            except (AttributeError, OSError, ValueError):
                pass
            os.dup2(saved, fd)
            os.close(saved)
            capture.seek(0)
            text = drop_lines(capture.read().decode("utf-8", "replace"), needle)
            if text:
                sys.stderr.write(text)
                sys.stderr.flush()


def warp_initialized() -> bool:
    """Whether Warp's runtime exists in this process (``wp.init()`` has run)."""
    try:
        from warp._src import context
    except ImportError:  # a Warp without the 1.19 layout: assume not, init is idempotent
        return False
    return getattr(context, "runtime", None) is not None


def init_warp(device=None) -> None:
    """Initialise Warp once, without its CUDA driver notice unless ``device`` names CUDA.

    Parameters
    ----------
    device : str or warp Device, optional
        The device the caller is about to use; ``None`` (Warp's default) and ``"cpu"`` silence
        the notice, ``"cuda..."`` keeps it.
    """
    import warp as wp

    if warp_initialized():
        return
    if wants_cuda(device):
        wp.init()
        return
    with filtered_stderr(DRIVER_NOTICE):
        wp.init()
