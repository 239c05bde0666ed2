"""Reading and writing files: OpenEXR, OpenVDB, NanoVDB, PNG/GIF previews, all written atomically.

The format modules are imported on first use (OpenEXR, Warp and Pillow are slow to import), so
that importing one of them does not import the others.
"""

from ..lazy import lazy_names

#: name -> module that defines it
_NAMES = {
    "atomic_path": "atomic", "atomic_write": "atomic",
    "ExrData": "exr", "ExrFileError": "exr", "read_exr": "exr", "write_exr": "exr", "write_image_exr": "exr",
    "NvdbFileError": "nvdb", "read_nvdb": "nvdb", "write_nvdb": "nvdb",
    "write_vdb": "vdb",
    "png_bytes": "preview", "write_gif": "preview", "write_png": "preview",
}

__all__ = sorted(_NAMES)


__getattr__, __dir__ = lazy_names(__name__, {name: (module, name) for name, module in _NAMES.items()})
