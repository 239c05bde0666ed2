"""Loading the Warp modules a task needs before it is timed, compiling them on a first run.

Warp compiles a module the first time one of its kernels is launched on a device and keeps the
binary in its kernel cache (``WARP_CACHE_PATH``, else ``~/.cache/warp/<version>``); a first run
spends seconds there, later runs milliseconds. ``load_kernels`` loads the modules up front, so
that a caller can say "compiling Warp kernels (first run only)" before it happens and keep the
time out of what it reports as propagation.
"""

from __future__ import annotations

import importlib
import logging
import os
import time

#: The kernel modules each task launches (Python module names).
TASK_MODULES = {
    "bresenham": ("warp_mas.kernels.bresenham", "warp_mas.kernels.shading"),
    "exact": ("warp_mas.kernels.exact", "warp_mas.kernels.shading"),
    "incremental": ("warp_mas.kernels.affected",),
    "view": ("warp_mas.render.view",),
    "interreflection": ("warp_mas.kernels.interreflection",),
}

COMPILE_MESSAGE = "compiling Warp kernels (first run only)"

log = logging.getLogger("warp_mas")


def modules_for(*tasks: str) -> list[str]:
    """The module names that ``tasks`` (keys of ``TASK_MODULES``) need, each once, in order."""
    names: list[str] = []
    for task in tasks:
        if task not in TASK_MODULES:
            raise ValueError(f"task must be one of {tuple(TASK_MODULES)}, got {task!r}")
        names += [n for n in TASK_MODULES[task] if n not in names]
    return names


def _warp_module(name: str):
    import warp as wp

    importlib.import_module(name)
    return wp.get_module(name)


def is_loaded(module, device) -> bool:
    """Whether ``module`` (a ``warp.Module``) is loaded on ``device`` in this process."""
    return any(context == device.context for context, _ in module.execs)


def is_cached(module, device) -> bool:
    """Whether ``module``'s binary for ``device`` is in the kernel cache (so loading it will not
    compile). Follows ``warp.Module.load`` of Warp 1.19; answers False if that layout changed."""
    import warp as wp

    try:
        block_dim = 1 if device.is_cpu else module.options["block_dim"]
        folder = os.path.join(wp.config.kernel_cache_dir, module.get_module_identifier(block_dim))
        binary = module._get_compile_output_name(device, block_dim=block_dim)
        meta = module._get_meta_name(block_dim=block_dim)
    except (AttributeError, TypeError, KeyError):
        return False
    return os.path.isfile(os.path.join(folder, binary)) and os.path.isfile(os.path.join(folder, meta))


def load_kernels(names, device=None, announce=None) -> dict:
    """Load (and, where the cache lacks them, compile) the Warp modules ``names`` on ``device``.

    Parameters
    ----------
    names : sequence of str
        Python module names, e.g. ``modules_for("bresenham")``.
    device : str or warp Device, optional
        Default: Warp's default device.
    announce : callable, optional
        ``announce(message)`` is called with ``COMPILE_MESSAGE`` before any compilation (default:
        the ``warp_mas`` logger at INFO level). Nothing is announced when every module is cached.

    Returns
    -------
    dict
        ``compiled``: the module names that were not in the cache; ``seconds``: load time.
    """
    import warp as wp

    from .quiet import init_warp

    init_warp(device)
    device = wp.get_device(device)
    modules = [_warp_module(name) for name in names]
    pending = [m for m in modules if not is_loaded(m, device)]
    compiled = [m.name for m in pending if not is_cached(m, device)]
    if compiled:
        (announce or log.info)(COMPILE_MESSAGE)
    start = time.perf_counter()
    if pending:
        wp.force_load(device=device, modules=pending)
    return {"compiled": compiled, "seconds": time.perf_counter() - start}
