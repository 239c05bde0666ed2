"""Reading and writing files: OpenEXR, OpenVDB, NanoVDB, PNG/GIF previews, all written atomically.

The format modules are imported on first use (OpenEXR, Warp and Pillow are slow to import), so
that importing one of them does not import the others.
"""

import importlib

#: name -> module that defines it
_NAMES = {
    "atomic_path": "atomic", "atomic_write": "atomic",
    "ExrData": "exr", "read_exr": "exr", "write_exr": "exr", "write_image_exr": "exr",
    "read_nvdb": "nvdb", "write_nvdb": "nvdb",
    "write_vdb": "vdb",
    "png_bytes": "preview", "write_gif": "preview", "write_png": "preview",
}

__all__ = sorted(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        value = getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'warp_mas.io' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_NAMES))
