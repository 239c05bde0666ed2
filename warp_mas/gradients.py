"""Gradients of the light propagation: vector-Jacobian products and a Warp-tape hook.

Three ways in, one engine underneath (:class:`DifferentiablePropagation`, which keeps everything
on the device and launches the hand-written adjoint kernels of ``warp_mas.kernels.adjoints``
next to the forward kernels):

* :func:`vjp` -- NumPy in, NumPy out: the gradients of ``sum(cotangent * shading)`` (plus an
  optional per-light term) with respect to the absorption grid, the lights' intensities and
  colours, and (``method="exact"``) the light positions.
* :func:`shade_on_tape` -- records the propagation on a ``wp.Tape`` for users who write their own
  Warp loss kernels; ``tape.backward(loss)`` then fills ``absorption.grad`` (and the intensity
  and colour arrays' ``.grad``).
* ``warp_mas.torch_interop.propagate_torch`` -- a ``torch.autograd.Function`` on top of the same
  engine.

The derivations, and what the gradient is at ``a == 1``, are in ``docs/gradients.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .blackboard import Blackboard
from .device_scene import DeviceScene, make_bricks
from .kernels import adjoints as ka
from .kernels import exact as ke
from .propagate import cast_bresenham, combine_constants, launch_shade, resolve_settings
from .scene import Scene
from .threads import check_threads, float_pieces, parallel_launch, threads_for

#: Cells per thread of the reductions (shading adjoint, absorbing box).
CHUNK = 1024

#: Fixed pieces of the float scatters on CPU threads (``warp_mas.threads.float_pieces``): the
#: per-light sums of the shading adjoint (tiny), and the Bresenham adjoint, whose work per
#: cell is small (a few deposits), so that more copies of the gradient would cost more than
#: they save.
SHADE_PIECES = 16
BRESENHAM_PIECES = 4


@dataclass
class ForwardState:
    """Device arrays of one forward pass, kept for its backward pass (never mutated after)."""

    absorption: wp.array
    transmission: wp.array
    extinction: wp.array
    box_lo: tuple[int, int, int]
    box_hi: tuple[int, int, int]
    radiance: wp.array
    blackboard: Blackboard
    per_light: wp.array
    shading: wp.array
    bricks: wp.array | None = None  # exact mode: which bricks of cells absorb (the march skips the rest)


class DifferentiablePropagation:
    """Forward propagation and its hand-written backward pass on device arrays.

    Parameters
    ----------
    scene : Scene
        Grid shape, lights and default settings; the absorption is passed to :meth:`forward`.
    method, combine, samples
        As for ``warp_mas.propagate`` (defaults from the scene's ``[render]`` table).
    device : str, optional
        Warp device.
    threads : int, optional
        CPU threads the kernels are split over, at most (small launches use fewer; default
        ``WARP_MAS_THREADS``, else every CPU this process may use); results are bit-identical
        for every thread count.

    Arrays are flat: absorption and shading ``(n_cells,)`` of ``wp.vec3`` in raster order of
    the grid (``grid_array.reshape(-1, 3)``), per-light shading ``(n_lights, n_cells)``.
    Every :meth:`forward` allocates new output arrays, so a recorded forward pass is never
    overwritten by a later one.
    """

    def __init__(self, scene: Scene, method=None, combine=None, *, samples=None, device=None, threads=None):
        self.method, self.combine, self.samples = resolve_settings(scene, method, combine, samples)
        check_threads(threads)
        self.scene = scene
        self.dscene = DeviceScene(scene, device, threads=threads)
        self.device = self.dscene.device
        self.grid = self.dscene.grid
        self.ndim = self.dscene.ndim
        self.n_cells = self.dscene.n_cells
        self.n_lights = self.dscene.n_lights
        self.weight = 1.0 / self.n_lights if self.combine == "mean" else 1.0

    # -- inputs ---------------------------------------------------------------------------------

    def absorption_array(self, absorption=None, requires_grad: bool = False) -> wp.array:
        """A flat ``(n_cells,)`` ``wp.vec3`` device array of ``absorption`` (default: the scene's)."""
        absorption = self.scene.absorption if absorption is None else np.asarray(absorption, np.float32)
        if absorption.shape != self.grid + (3,):
            raise ValueError(f"absorption must have shape {self.grid + (3,)}, got {absorption.shape}")
        return wp.array(np.ascontiguousarray(absorption.reshape(self.n_cells, 3)), dtype=wp.vec3,
                        device=self.device, requires_grad=requires_grad)

    def radiance_array(self, intensity: wp.array | None = None, color: wp.array | None = None) -> wp.array:
        """``intensity * color`` per light on the device (arrays default to the scene's lights)."""
        if intensity is None and color is None:
            return self.dscene.light_radiance
        intensity = self._intensity_array() if intensity is None else intensity
        color = self._color_array() if color is None else color
        radiance = wp.empty(self.n_lights, dtype=wp.vec3, device=self.device)
        wp.launch(ka.radiance_of, dim=self.n_lights, inputs=[intensity, color], outputs=[radiance],
                  device=self.device, record_tape=False)
        return radiance

    def _intensity_array(self) -> wp.array:
        return wp.array(self.scene.light_intensities, dtype=float, device=self.device)

    def _color_array(self) -> wp.array:
        return wp.array(self.scene.light_colors, dtype=wp.vec3, device=self.device)

    def _check_flat(self, array, shape, name: str):
        if not isinstance(array, wp.array):
            raise TypeError(f"{name} must be a warp array, got {type(array).__name__}")
        if array.dtype != wp.vec3 or tuple(array.shape) != tuple(shape):
            raise ValueError(f"{name} must be a wp.vec3 array of shape {tuple(shape)}, got dtype "
                             f"{getattr(array.dtype, '__name__', array.dtype)} and shape {tuple(array.shape)}")
        if array.device != self.device:
            raise ValueError(f"{name} is on device {array.device}, the propagation on {self.device}")

    # -- forward --------------------------------------------------------------------------------

    def forward(self, absorption: wp.array, radiance: wp.array | None = None, *,
                requires_grad: bool = False) -> ForwardState:
        """Propagate with the absorption ``absorption`` (flat ``wp.vec3`` array, not modified).

        ``requires_grad`` allocates ``.grad`` buffers on the returned shading arrays (for a tape).
        """
        self._check_flat(absorption, (self.n_cells,), "absorption")
        ds, dev, n, nl = self.dscene, self.device, self.n_cells, self.n_lights
        radiance = ds.light_radiance if radiance is None else radiance
        transmission = wp.empty(n, dtype=wp.vec3, device=dev)
        extinction = wp.empty(n, dtype=wp.vec3, device=dev)
        parallel_launch(ka.materials, dim=(n,), inputs=[absorption], outputs=[transmission, extinction], device=dev,
                        record_tape=False, threads=threads_for(n, "cells", ds.threads), balance=1,
                        sliced={"absorption": 0, "transmission": 0, "extinction": 0})
        box_lo, box_hi = self._absorbing_box(absorption)
        bricks = make_bricks(extinction, ds.shape3, dev, ds.threads) if self.method == "exact" else None
        blackboard = Blackboard(nl, self.grid, dev, floating=self.method == "exact")
        if self.method == "bresenham":
            cast_bresenham(ds, blackboard, ds.all_rays, absorption=absorption, record_tape=False)
        else:
            parallel_launch(ke.exact_gather, dim=(nl, n),
                            inputs=[extinction, ds.shape_vec, ds.light_positions, wp.vec3i(*box_lo), wp.vec3i(*box_hi),
                                    bricks, ds.all_cells, self.samples, ds.jitter],
                            outputs=[blackboard.records], device=dev, record_tape=False,
                            threads=threads_for(nl * n, "segments", ds.threads), split_axis=1, sliced={"cell_ids": 0})
        per_light = wp.empty((nl, n), dtype=wp.vec3, device=dev, requires_grad=requires_grad)
        shading = wp.empty(n, dtype=wp.vec3, device=dev, requires_grad=requires_grad)
        constants = combine_constants(radiance.numpy(), ds.light_falloff.numpy(), self.combine, nl)
        launch_shade(ds, blackboard, radiance, constants, per_light, shading, record_tape=False)
        return ForwardState(absorption, transmission, extinction, box_lo, box_hi, radiance, blackboard, per_light,
                            shading, bricks)

    def _absorbing_box(self, absorption: wp.array):
        big = np.iinfo(np.int32).max
        bounds = wp.array(np.array([big, big, big, -1, -1, -1], np.int32), dtype=wp.int32, device=self.device)
        wp.launch(ka.absorbing_box, dim=(self.n_cells + CHUNK - 1) // CHUNK,
                  inputs=[absorption, self.dscene.shape_vec, CHUNK], outputs=[bounds], device=self.device,
                  record_tape=False)
        b = bounds.numpy()
        if b[3] < 0:
            return (0, 0, 0), (0, 0, 0)
        return tuple(int(v) for v in b[:3]), tuple(int(v) + 1 for v in b[3:])

    # -- backward -------------------------------------------------------------------------------

    def backward(self, state: ForwardState, shading_grad: wp.array, per_light_grad: wp.array | None = None, *,
                 absorption_grad: wp.array | None = None, radiance_grad: wp.array | None = None,
                 want_position: bool = False):
        """Add the gradients of the forward pass ``state`` to the given arrays.

        Parameters
        ----------
        state : ForwardState
        shading_grad : wp.array, ``(n_cells,)`` vec3
            Cotangent of ``state.shading``.
        per_light_grad : wp.array, ``(n_lights, n_cells)`` vec3, optional
            Cotangent of ``state.per_light``.
        absorption_grad : wp.array, ``(n_cells,)`` vec3, optional
            Receives (``+=``) ``dL/da``.
        radiance_grad : wp.array, ``(n_lights,)`` vec3, optional
            Receives (``+=``) ``dL/d(intensity * color)``.
        want_position : bool
            ``method="exact"`` only: also compute the light-position gradient.

        Returns
        -------
        ndarray of float64, ``(n_lights, 3)`` in lifted ``(z, y, x)`` coordinates, or None
            The light-position gradient when ``want_position``.
        """
        ds, dev, n, nl = self.dscene, self.device, self.n_cells, self.n_lights
        self._check_flat(shading_grad, (n,), "shading_grad")
        if per_light_grad is not None:
            self._check_flat(per_light_grad, (nl, n), "per_light_grad")
        if absorption_grad is not None:
            self._check_flat(absorption_grad, (n,), "absorption_grad")
        if radiance_grad is not None:
            self._check_flat(radiance_grad, (nl,), "radiance_grad")
        if want_position and self.method != "exact":
            raise ValueError(f"light-position gradients need method='exact', got method={self.method!r}")
        bb = state.blackboard
        value_grad = wp.empty((nl, n), dtype=wp.vec3, device=dev)
        rad_grad = radiance_grad if radiance_grad is not None else wp.zeros(nl, dtype=wp.vec3, device=dev)
        falloff_pos = wp.zeros(nl, dtype=wp.vec3, device=dev)
        has_pl = per_light_grad is not None
        plg = per_light_grad if has_pl else wp.zeros((1, 1), dtype=wp.vec3, device=dev)
        # CPU threads: slices of the cell blocks; the per-light sums go through fixed pieces
        parallel_launch(ka.shade_adjoint, dim=(nl, (n + CHUNK - 1) // CHUNK),
                        inputs=[bb.records, ds.shape_vec, ds.light_positions64, state.radiance,
                                ds.light_falloff, self.weight, shading_grad, plg, int(has_pl), CHUNK, 0],
                        outputs=[value_grad, rad_grad, falloff_pos], device=dev, record_tape=False,
                        threads=threads_for(nl * n, "cells", ds.threads), split_axis=1, offset="b0",
                        partial=("radiance_grad", "position_grad"),
                        pieces=SHADE_PIECES)
        if absorption_grad is None and not want_position:
            return None
        if self.method == "bresenham":
            # CPU threads: slices of the rays, a fixed number of them (float sums, see threads)
            parallel_launch(ka.bresenham_adjoint, dim=(nl, ds.n_rays),
                            inputs=[state.transmission, ds.shape_vec, ds.light_cells, ds.ray_ends, ds.all_rays,
                                    value_grad],
                            outputs=[absorption_grad], device=dev, record_tape=False,
                            threads=threads_for(nl * ds.n_rays * max(ds.shape3), "ray_steps", ds.threads),
                            split_axis=1, sliced={"ray_ids": 0}, partial=("absorption_grad",),
                            pieces=float_pieces(12 * n, most=BRESENHAM_PIECES))
            return None
        # exact: absorption gradients need the whole segments, the position only the absorbing box
        grad_lo, grad_hi = ((0, 0, 0), ds.shape3) if absorption_grad is not None else (state.box_lo, state.box_hi)
        sigma_grad = wp.zeros(n, dtype=wp.vec3, device=dev)
        pos_cells = wp.zeros((nl, n) if want_position else (1, 1), dtype=wp.vec3, device=dev)
        # CPU threads: slices of the cells (a fixed number of them: float sums, see threads)
        parallel_launch(ka.exact_adjoint, dim=(nl, n),
                        inputs=[state.extinction, ds.shape_vec, ds.light_positions, wp.vec3i(*state.box_lo),
                                wp.vec3i(*state.box_hi), state.bricks, wp.vec3i(*grad_lo), wp.vec3i(*grad_hi),
                                ds.all_cells, self.samples,
                                ds.jitter, bb.records, value_grad, int(want_position)],
                        outputs=[sigma_grad, pos_cells], device=dev, record_tape=False,
                        threads=threads_for(nl * n, "segments", ds.threads),
                        split_axis=1, sliced={"cell_ids": 0, **({"position_grad": 1} if want_position else {})},
                        partial=("sigma_grad",), pieces=float_pieces(12 * n))
        if absorption_grad is not None:
            parallel_launch(ka.accumulate_absorption_grad, dim=(n,), inputs=[sigma_grad, state.transmission, 1],
                            outputs=[absorption_grad], device=dev, record_tape=False,
                            threads=threads_for(n, "cells", ds.threads), balance=1,
                            sliced={"raw": 0, "transmission": 0, "absorption_grad": 0})
        if not want_position:
            return None
        return pos_cells.numpy().astype(np.float64).sum(axis=1) + falloff_pos.numpy().astype(np.float64)

    # -- tape -----------------------------------------------------------------------------------

    def record(self, absorption: wp.array, intensity: wp.array | None = None, color: wp.array | None = None, *,
               tape: wp.Tape | None = None, per_light: bool = False):
        """Run the forward pass and register its backward on ``tape`` (default: the active one).

        Returns ``shading`` (``(n_cells,)`` vec3, with ``.grad``), or ``(shading, per_light)``.
        """
        self._check_flat(absorption, (self.n_cells,), "absorption")
        if intensity is not None:
            if not isinstance(intensity, wp.array) or intensity.dtype != wp.float32 or \
                    tuple(intensity.shape) != (self.n_lights,):
                raise ValueError(f"intensity must be a float32 warp array of shape ({self.n_lights},), got "
                                 f"{getattr(intensity, 'shape', type(intensity).__name__)}")
        if color is not None:
            self._check_flat(color, (self.n_lights,), "color")
        tape = _active_tape() if tape is None else tape
        radiance = self.radiance_array(intensity, color)
        state = self.forward(absorption, radiance, requires_grad=True)
        if tape is not None:
            intensity_in = intensity if intensity is not None else self._intensity_array()
            color_in = color if color is not None else self._color_array()
            want_i = intensity is not None and intensity.requires_grad
            want_c = color is not None and color.requires_grad

            def backward():
                rg = wp.zeros(self.n_lights, dtype=wp.vec3, device=self.device) if (want_i or want_c) else None
                self.backward(state, state.shading.grad, state.per_light.grad if per_light else None,
                              absorption_grad=absorption.grad if absorption.requires_grad else None,
                              radiance_grad=rg)
                if rg is not None:
                    dummy_i = wp.zeros(1, dtype=float, device=self.device)
                    dummy_c = wp.zeros(1, dtype=wp.vec3, device=self.device)
                    wp.launch(ka.radiance_param_grad, dim=self.n_lights,
                              inputs=[rg, intensity_in, color_in, int(want_i), int(want_c)],
                              outputs=[intensity.grad if want_i else dummy_i, color.grad if want_c else dummy_c],
                              device=self.device, record_tape=False)

            arrays = [state.shading] + ([state.per_light] if per_light else [])
            arrays += [a for a in (absorption, intensity, color) if a is not None and a.requires_grad]
            tape.record_func(backward=backward, arrays=arrays)
        return (state.shading, state.per_light) if per_light else state.shading


def _active_tape():
    """The ``wp.Tape`` whose ``with`` block is open, if any."""
    try:
        import warp._src.context as context
    except ImportError:  # pragma: no cover - older layouts
        import warp.context as context
    runtime = getattr(context, "runtime", None)
    return getattr(runtime, "tape", None) if runtime is not None else None


def absorption_array(scene: Scene, device=None, requires_grad: bool = True) -> wp.array:
    """The scene's absorption as the flat ``(n_cells,)`` ``wp.vec3`` array :func:`shade_on_tape` takes."""
    absorption = np.ascontiguousarray(scene.absorption.reshape(-1, 3), dtype=np.float32)
    return wp.array(absorption, dtype=wp.vec3, device=device, requires_grad=requires_grad)


def shade_on_tape(scene: Scene, absorption: wp.array, intensity: wp.array | None = None,
                  color: wp.array | None = None, method=None, combine=None, *, samples=None, device=None,
                  tape: wp.Tape | None = None, per_light: bool = False, threads: int | None = None):
    """Propagate on the device and record the hand-written backward on a ``wp.Tape``.

    Call it inside ``with tape:`` (or pass ``tape=``), follow it with your own Warp kernels that
    turn the shading into a scalar loss, and ``tape.backward(loss)`` adds the gradients to
    ``absorption.grad`` (and to ``intensity.grad`` / ``color.grad`` for those arrays that have
    ``requires_grad=True``).

    Parameters
    ----------
    scene : Scene
        Grid shape, lights (positions, falloffs) and default settings. Its own absorption grid
        is not used: ``absorption`` is.
    absorption : wp.array
        Flat ``(n_cells,)`` array of ``wp.vec3`` (``grid.reshape(-1, 3)``, see
        :func:`absorption_array`), values in ``[0, 1]``; ``requires_grad=True`` for its gradient.
        It is read once; later changes to it do not affect the recorded pass.
    intensity : wp.array, optional
        ``(n_lights,)`` float32 intensities replacing the scene's.
    color : wp.array, optional
        ``(n_lights,)`` ``wp.vec3`` colours replacing the scene's.
    method, combine, samples
        As for ``warp_mas.propagate``.
    device : str, optional
        Default: the device of ``absorption``.
    tape : wp.Tape, optional
        Default: the tape whose ``with`` block is open; with neither, nothing is recorded.
    per_light : bool
        Also return the per-light shading (``(n_lights, n_cells)`` vec3), whose ``.grad`` is
        read too.
    threads : int, optional
        CPU threads, as for ``warp_mas.propagate``.

    Returns
    -------
    wp.array or (wp.array, wp.array)
        ``shading``: ``(n_cells,)`` vec3 with a ``.grad`` buffer (new arrays on every call).
    """
    if not isinstance(absorption, wp.array):
        raise TypeError(f"absorption must be a warp array, got {type(absorption).__name__}")
    engine = DifferentiablePropagation(scene, method, combine, samples=samples,
                                       device=absorption.device if device is None else device, threads=threads)
    return engine.record(absorption, intensity, color, tape=tape, per_light=per_light)


def _as_cotangent(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    if hasattr(value, "numpy") and not isinstance(value, np.ndarray):
        value = value.numpy()
    try:
        arr = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers, got {type(value).__name__}") from None
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)} (the shading's), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{name} must be finite, got {arr[bad]} at index {bad}")
    return np.ascontiguousarray(arr)


def vjp(scene: Scene, cotangent, method=None, combine=None, *, samples=None, device=None,
        per_light_cotangent=None, bounces=None, threads: int | None = None) -> dict:
    """Gradients of ``L = sum(cotangent * shading) + sum(per_light_cotangent * per_light)``.

    Parameters
    ----------
    scene : Scene
    cotangent : array_like, shape ``grid + (3,)``
        Weight of each shading value (e.g. ``dLoss/dshading`` of a downstream loss).
    method, combine, samples, device
        As for ``warp_mas.propagate``.
    per_light_cotangent : array_like, shape ``(n_lights,) + grid + (3,)``, optional
        Weight of each per-light shading value.
    bounces : int, optional
        Orders of diffuse reflection in ``shading`` (as for ``propagate``; default the scene's
        ``[render]`` setting, else 0). With bounces the result also has ``"albedo"``, and the
        reflected light's gradients (through every bounce, every face on its own:
        ``cluster_theta=0``) are added; ``per_light_cotangent`` is then refused.
    threads : int, optional
        CPU threads the kernels are split over, at most (small launches use fewer; default
        ``WARP_MAS_THREADS``, else every CPU this process may use). The gradients are
        bit-identical for every thread count.

    Returns
    -------
    dict
        ``"absorption"``: float32, ``grid + (3,)``; ``"intensity"``: float64 ``(n_lights,)``;
        ``"color"``: float64 ``(n_lights, 3)``; with ``method="exact"`` also ``"position"``:
        float64 ``(n_lights, ndim)`` in grid coordinates (array-axis order).

    Notes
    -----
    Ray counts (Bresenham) and which cells a ray visits are piecewise constant and have no
    gradient. Bresenham, ``a == 1``: the traversal is held fixed (one-sided derivative of the
    deposits the ray made). Exact, ``a == 1``: the absorption gradient is defined as 0. See
    ``docs/gradients.md``.
    """
    method, combine, samples = resolve_settings(scene, method, combine, samples)
    from .propagate import resolve_bounces

    bounces = resolve_bounces(scene, method, bounces)
    check_threads(threads)
    grid = scene.shape
    cot = _as_cotangent(cotangent, grid + (3,), "cotangent")
    plc = None
    if per_light_cotangent is not None:
        if bounces:
            raise ValueError(f"per_light_cotangent is not supported with bounces={bounces!r}; weight the "
                             f"combined shading (cotangent) instead")
        plc = _as_cotangent(per_light_cotangent, (len(scene.lights),) + grid + (3,), "per_light_cotangent")
    engine = DifferentiablePropagation(scene, method, combine, samples=samples, device=device, threads=threads)
    dev, n, nl = engine.device, engine.n_cells, engine.n_lights
    state = engine.forward(engine.absorption_array())
    shading_grad = wp.array(cot.reshape(n, 3), dtype=wp.vec3, device=dev)
    per_light_grad = None if plc is None else wp.array(plc.reshape(nl, n, 3), dtype=wp.vec3, device=dev)
    absorption_grad = wp.zeros(n, dtype=wp.vec3, device=dev)
    radiance_grad = wp.zeros(nl, dtype=wp.vec3, device=dev)
    position = engine.backward(state, shading_grad, per_light_grad, absorption_grad=absorption_grad,
                               radiance_grad=radiance_grad, want_position=method == "exact")
    rg = radiance_grad.numpy().astype(np.float64)
    color = np.array([l.color for l in scene.lights], np.float64)
    intensity = np.array([l.intensity for l in scene.lights], np.float64)
    out = {
        "absorption": absorption_grad.numpy().reshape(grid + (3,)),
        "intensity": (rg * color).sum(axis=1),
        "color": rg * intensity[:, None],
    }
    if position is not None:
        out["position"] = position[:, 3 - scene.ndim:]
    if bounces:
        from .interreflection import bounce_vjp

        weight = 1.0 / len(scene.lights) if combine == "mean" else 1.0
        reflected = bounce_vjp(scene, cot, bounces, weight, device=device)
        out["absorption"] = out["absorption"] + reflected["absorption"]
        out["albedo"] = reflected["albedo"]
    return out
