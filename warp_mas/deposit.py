"""Launching the Bresenham deposit: a ray per thread on a GPU, strip-mined on a CPU.

Both kernels (``warp_mas.kernels.bresenham``) write the same records, bit for bit. On a CPU a
launch runs its indices one after the other, and ``bresenham_deposit_strips`` uses that order:
each launch index walks a group of neighbouring rays a few steps at a time, so that a ray finds
the cache lines the ray before it used still in L1 (1.3-1.45x the one-ray-per-index deposit on
the 2D 512^2 and 1024^2 benchmark rooms). It keeps each ray's walk between its turns in two
scratch arrays of ``(n_lights, n_rays)``: 28 bytes per light and ray, against the blackboard's 32
per light and cell.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import host_buffers
from .kernels import bresenham as kb


def deposit_launch(absorption: wp.array, shape_vec, light_cells: wp.array, ray_ends: wp.array, ray_ids: wp.array,
                   sign: int, axes, records: wp.array, spill: wp.array, ray_steps: wp.array, *,
                   group: int = kb.STRIP_RAYS):
    """``(kernel, dim, inputs, outputs, sliced)`` of the deposit of the rays ``ray_ids`` of
    every light in ``light_cells`` through ``absorption`` (``(n_cells,)`` vec3) on their device
    (``records``'): for ``wp.launch`` or, with
    ``sliced`` (the arguments indexed by light), ``warp_mas.threads.parallel_launch`` split
    along the lights (axis 0). ``axes``: the split axes (``warp_mas.orthants``; ``NO_SPLIT``
    for none, ``spill`` then unused); ``group``: rays per launch index on a CPU."""
    device = records.device
    n_lights, n_ids = light_cells.shape[0], ray_ids.shape[0]
    inputs = [absorption, shape_vec, light_cells, ray_ends, ray_ids, wp.int64(sign), wp.vec3i(*axes)]
    sliced = {"light_cells": 0, "records": 0, "spill": 0, "ray_steps": 0}
    if not device.is_cpu:
        return kb.bresenham_deposit, (n_lights, n_ids), inputs, [records, spill, ray_steps], sliced
    walk = host_buffers.take((n_lights, n_ids, 4), np.int32, zero=False)
    energy = host_buffers.take((n_lights, n_ids, 3), np.float32, zero=False)
    outputs = [records, spill, ray_steps, wp.array(walk, dtype=wp.vec4i, device=device, copy=False),
               wp.array(energy, dtype=wp.vec3, device=device, copy=False)]
    return (kb.bresenham_deposit_strips, (n_lights, -(-n_ids // group)), inputs + [int(group)], outputs,
            {**sliced, "walk": 0, "energy": 0})
