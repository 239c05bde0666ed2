"""Inverse design: find the absorption inside a design region that casts a target shading.

The absorption of the design cells is ``sigmoid(logits)`` (always inside ``(0, 1)``), the loss the
mean squared difference to the target over a target region (a wall, a plane), and the logits
move by Adam. Every step runs on the device: the forward propagation, a loss kernel that also
writes the loss's cotangent, the hand-written backward pass (``warp_mas.gradients``) and an Adam
kernel; only the loss value comes back to the host.

:func:`shadow_example_2d` and :func:`shadow_example_3d` build the examples of
``docs/gradients.md``: a letter drawn with boxes casts its shadow onto a wall (2D) or onto a
plane (3D), and the optimiser recovers an absorption that casts the same shadow.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
import warp as wp

from .gradients import DifferentiablePropagation
from .kernels import adjoints as ka
from .propagate import propagate
from .scene import PointLight, Scene


def _mask(mask, grid, name: str) -> np.ndarray:
    arr = np.asarray(mask)
    if arr.shape != tuple(grid):
        raise ValueError(f"{name} must be a boolean array of the grid's shape {tuple(grid)}, got shape {arr.shape}")
    if arr.dtype != bool:
        raise TypeError(f"{name} must be a boolean array, got dtype {arr.dtype}")
    if not arr.any():
        raise ValueError(f"{name} must select at least one cell, got an all-False mask")
    return arr


def optimize_absorption(scene: Scene, target, region_mask, steps: int = 200, lr: float = 0.1, method=None,
                        device=None, *, target_mask=None, combine=None, samples=None, init: float = 0.5,
                        betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
    """Optimise the absorption of the design region so that the shading matches ``target``.

    Parameters
    ----------
    scene : Scene
        Lights, grid and the fixed absorption outside the design region.
    target : array_like, shape ``grid + (3,)``
        Wanted shading (only the cells of ``target_mask`` count).
    region_mask : bool array, shape ``grid``
        The design cells, whose absorption is free (``sigmoid`` of a logit, so in ``(0, 1)``).
    steps : int
        Adam steps.
    lr : float
        Adam learning rate (on the logits).
    method, combine, samples, device
        As for ``warp_mas.propagate``.
    target_mask : bool array, shape ``grid``, optional
        Where the loss is measured (the wall); default: every cell outside the design region.
    init : float
        Starting absorption of the design cells, in ``(0, 1)``.
    betas, eps
        Adam's moment decay rates and denominator offset.

    Returns
    -------
    absorption : ndarray of float32, ``grid + (3,)``
        The scene's absorption with the optimised design region.
    losses : ndarray of float64, ``(steps + 1,)``
        The loss before each step, and last the loss of the returned absorption. The loss is
        the mean over the target cells and channels of ``(shading - target)**2``.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a warp_mas.Scene, got {type(scene).__name__}")
    grid = scene.shape
    target = np.asarray(target, dtype=np.float32)
    if target.shape != grid + (3,):
        raise ValueError(f"target must have shape {grid + (3,)}, got {target.shape}")
    region = _mask(region_mask, grid, "region_mask")
    target_mask = ~region if target_mask is None else _mask(target_mask, grid, "target_mask")
    if isinstance(steps, bool) or not isinstance(steps, Integral) or steps < 0:
        raise ValueError(f"steps must be an int >= 0, got {steps!r}")
    if not isinstance(lr, Real) or not lr > 0:
        raise ValueError(f"lr must be > 0, got {lr!r}")
    if not 0.0 < init < 1.0:
        raise ValueError(f"init must be in (0, 1), got {init!r}")
    beta1, beta2 = (float(b) for b in betas)

    engine = DifferentiablePropagation(scene, method, combine, samples=samples, device=device)
    dev, n = engine.device, engine.n_cells
    absorption = scene.absorption.copy()
    absorption[region] = init
    a_wp = engine.absorption_array(absorption)
    design = wp.array(np.flatnonzero(region.ravel()).astype(np.int32), dtype=wp.int32, device=dev)
    nd = design.shape[0]
    logits = wp.array(np.full((nd, 3), np.log(init / (1.0 - init)), np.float32), dtype=wp.vec3, device=dev)
    m = wp.zeros(nd, dtype=wp.vec3, device=dev)
    v = wp.zeros(nd, dtype=wp.vec3, device=dev)
    weight = target_mask.ravel().astype(np.float32) / np.float32(3 * target_mask.sum())
    weight_wp = wp.array(weight, dtype=float, device=dev)
    target_wp = wp.array(target.reshape(n, 3), dtype=wp.vec3, device=dev)
    shading_grad = wp.empty(n, dtype=wp.vec3, device=dev)
    absorption_grad = wp.zeros(n, dtype=wp.vec3, device=dev)
    loss = wp.zeros(1, dtype=wp.float64, device=dev)
    losses = []

    def evaluate():
        state = engine.forward(a_wp)
        loss.zero_()
        wp.launch(ka.masked_squared_error, dim=n, inputs=[state.shading, target_wp, weight_wp],
                  outputs=[loss, shading_grad], device=dev, record_tape=False)
        losses.append(float(loss.numpy()[0]))
        return state

    for step in range(1, steps + 1):
        state = evaluate()
        absorption_grad.zero_()
        engine.backward(state, shading_grad, absorption_grad=absorption_grad)
        wp.launch(ka.adam_logits, dim=nd,
                  inputs=[design, absorption_grad, float(lr), beta1, beta2, float(eps), 1.0 - beta1 ** step,
                          1.0 - beta2 ** step],
                  outputs=[logits, m, v, a_wp], device=dev, record_tape=False)
    evaluate()
    return a_wp.numpy().reshape(grid + (3,)).copy(), np.array(losses)


# -- examples --------------------------------------------------------------------------------


@dataclass
class DesignProblem:
    """An inverse-design example: the scene (design region empty), the target and the masks."""

    scene: Scene
    target: np.ndarray
    region_mask: np.ndarray
    target_mask: np.ndarray
    truth: np.ndarray  # the absorption that casts ``target``


#: A tinted semi-opaque material for the letters (red passes least).
LETTER_MATERIAL = (0.7, 0.45, 0.25)
#: A lighter tint for the spine of the 2D "E".
SPINE_MATERIAL = (0.3, 0.2, 0.1)


def _problem(grid, light, region, boxes, wall, method, device) -> DesignProblem:
    """``boxes``: ``(index, material)`` pairs drawn in order into an empty grid."""
    truth = np.zeros(grid + (3,), np.float32)
    for box, material in boxes:
        truth[box] = material
    region_mask = np.zeros(grid, bool)
    region_mask[region] = True
    target_mask = np.zeros(grid, bool)
    target_mask[wall] = True
    truth_scene = Scene(absorption=truth, lights=[light], name="letter")
    target = propagate(truth_scene, method=method, device=device).shading
    scene = truth_scene.replace(absorption=np.zeros_like(truth), name="design")
    return DesignProblem(scene, target, region_mask, target_mask, truth)


def shadow_example_2d(shape=(40, 48), method="bresenham", device=None) -> DesignProblem:
    """A 2D letter "E", seen edge-on by a light at the left edge, shadows the right-hand wall.

    The letter is drawn with boxes: a spine (a lighter tint, facing the light) and three arms;
    its shadow on the wall (the last eighth of the columns) is a tinted band crossed by three
    dark stripes. The design region is a block around the letter, in the middle of the grid.
    """
    ny, nx = (int(v) for v in shape)
    if ny < 16 or nx < 16:
        raise ValueError(f"shape must be at least (16, 16), got {shape}")
    x0, x1 = nx // 2, (3 * nx) // 4
    cy, h = ny // 2, max(3, ny // 6)
    region = (slice(cy - h - 2, cy + h + 3), slice(x0 - 1, x1))
    spine = (slice(cy - h, cy + h + 1), slice(x0, x0 + 1))
    arms = [(slice(y, y + 1), slice(x0 + 1, x0 + 3)) for y in (cy - h, cy, cy + h)]
    wall = (slice(None), slice(nx - max(2, nx // 8), nx))
    light = PointLight(position=(cy + 0.25, 1.5))
    boxes = [(spine, SPINE_MATERIAL)] + [(arm, LETTER_MATERIAL) for arm in arms]
    return _problem((ny, nx), light, region, boxes, wall, method, device)


def shadow_example_3d(shape=(16, 16, 16), method="bresenham", device=None) -> DesignProblem:
    """A 3D "L" of two boxes (two cells deep along x) shadows the far plane ``x = nx - 1``.

    The light sits near the ``x = 0`` face, close to the grid's axis; the design region is a
    four-cell-deep slab around the letter, half-way to the plane.
    """
    nz, ny, nx = (int(v) for v in shape)
    if min(shape) < 10:
        raise ValueError(f"shape must be at least (10, 10, 10), got {shape}")
    x0 = nx // 2
    cz, cy = nz // 2, ny // 2
    hz, hy = max(2, nz // 6), max(2, ny // 6)
    region = (slice(cz - hz - 2, cz + hz + 2), slice(cy - hy - 2, cy + hy + 2), slice(x0 - 1, x0 + 3))
    stem = (slice(cz - hz, cz + hz), slice(cy - hy, cy - hy + 1), slice(x0, x0 + 2))
    foot = (slice(cz + hz - 1, cz + hz), slice(cy - hy, cy + hy), slice(x0, x0 + 2))
    wall = (slice(None), slice(None), slice(nx - 1, nx))
    light = PointLight(position=(nz / 2 + 0.25, ny / 2 + 0.25, 1.5))
    return _problem((nz, ny, nx), light, region, [(stem, LETTER_MATERIAL), (foot, LETTER_MATERIAL)], wall, method,
                    device)


__all__ = ["DesignProblem", "optimize_absorption", "shadow_example_2d", "shadow_example_3d"]
