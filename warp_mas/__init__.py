"""warp-mas: light propagation through 2D and 3D absorption grids with NVIDIA Warp.

The paper's three steps (Andrade, Ramos, Kotsarenko, "A Multi-Agent System Approach Applied to
Light Raycasting") are three modules: ``scene`` (initialisation), ``propagate`` (light
propagation into the ``blackboard``) and ``kernels.shading`` (shading computation).
"""

__version__ = "0.1.0"

import sys
import types

from .lazy import lazy_names
from .scene import EMPTY, OPAQUE, PointLight, Scene

#: Names imported on first use, so that ``import warp_mas`` (and ``warp-mas --help``) import
#: neither Warp nor OpenEXR, torch or Pillow: name -> (module, attribute). Everything that
#: launches a kernel imports Warp, so only ``scene`` (NumPy) is imported eagerly.
_LAZY = {
    "Blackboard": ("blackboard", "Blackboard"),
    "propagate": ("propagate", "propagate"),
    "Result": ("result", "Result"),
    "load_scene": ("scenefile", "load_scene"),
    "loads_scene": ("scenefile", "loads_scene"),
    "write_exr": ("io.exr", "write_exr"),
    "read_exr": ("io.exr", "read_exr"),
    "write_nvdb": ("io.nvdb", "write_nvdb"),
    "read_nvdb": ("io.nvdb", "read_nvdb"),
    "write_vdb": ("io.vdb", "write_vdb"),
    "vjp": ("gradients", "vjp"),
    "shade_on_tape": ("gradients", "shade_on_tape"),
    "absorption_array": ("gradients", "absorption_array"),
    "DifferentiablePropagation": ("gradients", "DifferentiablePropagation"),
    "propagate_torch": ("torch_interop", "propagate_torch"),
    "optimize_absorption": ("inverse_design", "optimize_absorption"),
    "Camera": ("render", "Camera"),
    "render_view": ("render", "render_view"),
    "Propagator": ("incremental", "Propagator"),
    "animate": ("animate", "animate"),
}

__all__ = ["__version__", "EMPTY", "OPAQUE", "PointLight", "Scene", *sorted(_LAZY)]


__getattr__, __dir__ = lazy_names(__name__, _LAZY)


class _Package(types.ModuleType):
    """The package's module type: importing the submodule ``warp_mas.propagate`` must not
    replace the function ``warp_mas.propagate`` (Python sets a package attribute for every
    submodule it imports; the submodule stays in ``sys.modules``)."""

    def __setattr__(self, name, value):
        if name in _LAZY and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
