"""Reading and writing files: OpenEXR, NanoVDB, PNG/GIF previews, all written atomically."""

from .atomic import atomic_path, atomic_write
from .exr import ExrData, ExrFileError, read_exr, write_exr, write_image_exr
from .nvdb import NvdbFileError, read_nvdb, write_nvdb
from .preview import write_gif, write_png

__all__ = ["ExrData", "ExrFileError", "NvdbFileError", "atomic_path", "atomic_write", "read_exr", "read_nvdb", "write_exr", "write_gif",
           "write_image_exr", "write_nvdb", "write_png"]
