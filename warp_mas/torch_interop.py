"""PyTorch autograd for the light propagation (needs the optional ``torch`` package).

>>> import torch, warp_mas as wm                                   # doctest: +SKIP
>>> from warp_mas.torch_interop import propagate_torch             # doctest: +SKIP
>>> a = torch.tensor(scene.absorption, requires_grad=True)         # doctest: +SKIP
>>> shading = propagate_torch(a, scene, method="exact")            # doctest: +SKIP
>>> ((shading - target) ** 2).mean().backward()                    # doctest: +SKIP
>>> a.grad                                                         # doctest: +SKIP

Tensors cross to Warp without copies (``wp.from_torch`` / ``wp.to_torch``) when they are float32
and contiguous; the backward pass is the hand-written one of ``warp_mas.gradients``. Warp runs on
the device of the absorption tensor (on CUDA, on PyTorch's current stream).
"""

from __future__ import annotations

import contextlib

import warp as wp

from .gradients import DifferentiablePropagation
from .scene import Scene

try:  # pragma: no cover - exercised only where torch is installed
    import torch
except ImportError:  # pragma: no cover
    torch = None


def _require_torch():
    if torch is None:
        raise ImportError("warp_mas.torch_interop needs PyTorch: pip install torch (or warp-mas[torch])")


def _stream_scope(tensor):
    if tensor.device.type == "cuda":
        return wp.ScopedStream(wp.stream_from_torch(tensor.device))
    return contextlib.nullcontext()


def _to_warp(tensor, dtype):
    """Zero-copy view of a float32 contiguous tensor (a contiguous float32 copy otherwise)."""
    tensor = tensor.detach()
    if tensor.dtype != torch.float32 or not tensor.is_contiguous():
        tensor = tensor.to(torch.float32).contiguous()
    if dtype is wp.vec3:
        tensor = tensor.reshape(-1, 3)
    return wp.from_torch(tensor, dtype=dtype, requires_grad=False)


if torch is not None:

    class PropagateFunction(torch.autograd.Function):
        """``(absorption, intensity, color) -> (shading, per_light)`` with the hand-written VJP."""

        @staticmethod
        def forward(ctx, absorption, intensity, color, engine: DifferentiablePropagation):
            grid, nl = engine.grid, engine.n_lights
            with _stream_scope(absorption):
                a_wp = _to_warp(absorption, wp.vec3)
                i_wp = None if intensity is None else _to_warp(intensity, wp.float32)
                c_wp = None if color is None else _to_warp(color, wp.vec3)
                radiance = engine.radiance_array(i_wp, c_wp)
                state = engine.forward(a_wp, radiance)
            ctx.engine = engine
            ctx.state = state
            ctx.set_materialize_grads(False)
            ctx.save_for_backward(intensity if intensity is not None else torch.empty(0),
                                  color if color is not None else torch.empty(0))
            shading = wp.to_torch(state.shading, requires_grad=False).reshape(grid + (3,))
            per_light = wp.to_torch(state.per_light, requires_grad=False).reshape((nl,) + grid + (3,))
            return shading, per_light

        @staticmethod
        def backward(ctx, grad_shading, grad_per_light):
            engine, state = ctx.engine, ctx.state
            intensity, color = ctx.saved_tensors
            need_a, need_i, need_c = ctx.needs_input_grad[:3]
            if grad_shading is None and grad_per_light is None:
                return None, None, None, None
            ref = grad_shading if grad_shading is not None else grad_per_light
            n, nl = engine.n_cells, engine.n_lights
            with _stream_scope(ref):
                if grad_shading is None:
                    grad_shading = torch.zeros(engine.grid + (3,), dtype=torch.float32, device=ref.device)
                sg = _to_warp(grad_shading, wp.vec3)
                pg = None
                if grad_per_light is not None:
                    pg = _to_warp(grad_per_light, wp.vec3).reshape((nl, n))
                grad_a = torch.zeros((n, 3), dtype=torch.float32, device=ref.device) if need_a else None
                ag = wp.from_torch(grad_a, dtype=wp.vec3, requires_grad=False) if need_a else None
                grad_rad = torch.zeros((nl, 3), dtype=torch.float32, device=ref.device) if (need_i or need_c) else None
                rg = wp.from_torch(grad_rad, dtype=wp.vec3, requires_grad=False) if grad_rad is not None else None
                engine.backward(state, sg, pg, absorption_grad=ag, radiance_grad=rg)
            grad_i = grad_c = None
            if grad_rad is not None:
                base_color = color.detach() if color.numel() else torch.as_tensor(
                    engine.scene.light_colors, device=grad_rad.device)
                base_int = intensity.detach() if intensity.numel() else torch.as_tensor(
                    engine.scene.light_intensities, device=grad_rad.device)
                if need_i:
                    grad_i = (grad_rad * base_color.to(grad_rad.dtype)).sum(dim=-1).to(intensity.dtype)
                if need_c:
                    grad_c = (grad_rad * base_int.to(grad_rad.dtype)[:, None]).to(color.dtype)
            if grad_a is not None:
                grad_a = grad_a.reshape(engine.grid + (3,))
            return grad_a, grad_i, grad_c, None
else:  # pragma: no cover
    PropagateFunction = None


def propagate_torch(absorption, scene, method=None, combine=None, *, samples=None, device=None, intensity=None,
                    color=None, per_light: bool = False):
    """Differentiable shading of ``scene`` with the absorption grid ``absorption`` (a tensor).

    Parameters
    ----------
    absorption : torch.Tensor, shape ``grid + (3,)``
        Values in ``[0, 1]``; float32 and contiguous crosses to Warp without a copy.
    scene : Scene or DifferentiablePropagation
        Lights, grid shape and default settings (its own absorption is not used). Passing a
        ``DifferentiablePropagation`` reuses its device arrays across calls (then ``method``,
        ``combine``, ``samples`` and ``device`` must be left unset).
    method, combine, samples
        As for ``warp_mas.propagate``.
    device : str, optional
        Warp device; default: the one of ``absorption`` (a tensor on ``cuda:1`` runs on ``cuda:1``).
    intensity : torch.Tensor, ``(n_lights,)``, optional
        Light intensities replacing the scene's (differentiable).
    color : torch.Tensor, ``(n_lights, 3)``, optional
        Light colours replacing the scene's (differentiable).
    per_light : bool
        Also return the per-light shading.

    Returns
    -------
    torch.Tensor or (torch.Tensor, torch.Tensor)
        ``shading`` (``grid + (3,)``), and ``per_light`` (``(n_lights,) + grid + (3,)``) if asked,
        on the device of ``absorption``.
    """
    _require_torch()
    if not isinstance(absorption, torch.Tensor):
        raise TypeError(f"absorption must be a torch.Tensor, got {type(absorption).__name__}")
    wp.init()
    if isinstance(scene, DifferentiablePropagation):
        if any(v is not None for v in (method, combine, samples, device)):
            raise ValueError("method, combine, samples and device come from the DifferentiablePropagation; "
                             "leave them unset")
        engine = scene
    elif isinstance(scene, Scene):
        wp_device = wp.device_from_torch(absorption.device) if device is None else device
        engine = DifferentiablePropagation(scene, method, combine, samples=samples, device=wp_device)
    else:
        raise TypeError(f"scene must be a warp_mas.Scene or DifferentiablePropagation, got {type(scene).__name__}")
    if tuple(absorption.shape) != engine.grid + (3,):
        raise ValueError(f"absorption must have shape {engine.grid + (3,)}, got {tuple(absorption.shape)}")
    if wp.device_from_torch(absorption.device) != engine.device:
        raise ValueError(f"absorption is on {absorption.device}, the propagation on {engine.device}")
    nl = engine.n_lights
    if intensity is not None and tuple(intensity.shape) != (nl,):
        raise ValueError(f"intensity must have shape ({nl},), got {tuple(intensity.shape)}")
    if color is not None and tuple(color.shape) != (nl, 3):
        raise ValueError(f"color must have shape ({nl}, 3), got {tuple(color.shape)}")
    shading, per_light_out = PropagateFunction.apply(absorption, intensity, color, engine)
    return (shading, per_light_out) if per_light else shading


__all__ = ["PropagateFunction", "propagate_torch"]
