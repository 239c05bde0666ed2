"""warp-mas: light propagation through 2D and 3D absorption grids with NVIDIA Warp.

The paper's three steps (Andrade, Ramos, Kotsarenko, "A Multi-Agent System Approach Applied to
Light Raycasting") are three modules: ``scene`` (initialisation), ``propagate`` (light
propagation into the ``blackboard``) and ``kernels.shading`` (shading computation).
"""

__version__ = "0.1.0"

from .animate import animate  # a function named like its module: bound here, after the module
from .blackboard import Blackboard
from .propagate import propagate
from .result import Result
from .scene import EMPTY, OPAQUE, PointLight, Scene

#: Names imported on first use (file formats, torch, rendering), so that ``import warp_mas``
#: stays light: name -> (module, attribute).
_LAZY = {
    "load_scene": ("scenefile", "load_scene"),
    "loads_scene": ("scenefile", "loads_scene"),
    "write_exr": ("io.exr", "write_exr"),
    "read_exr": ("io.exr", "read_exr"),
    "write_nvdb": ("io.nvdb", "write_nvdb"),
    "read_nvdb": ("io.nvdb", "read_nvdb"),
    "vjp": ("gradients", "vjp"),
    "shade_on_tape": ("gradients", "shade_on_tape"),
    "absorption_array": ("gradients", "absorption_array"),
    "DifferentiablePropagation": ("gradients", "DifferentiablePropagation"),
    "propagate_torch": ("torch_interop", "propagate_torch"),
    "optimize_absorption": ("inverse_design", "optimize_absorption"),
    "Camera": ("render", "Camera"),
    "render_view": ("render", "render_view"),
    "Propagator": ("incremental", "Propagator"),
}

__all__ = ["__version__", "animate", "Blackboard", "EMPTY", "OPAQUE", "PointLight", "Result", "Scene", "propagate",
           *sorted(_LAZY)]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'warp_mas' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
