"""Tone-mapped previews: PNG stills and GIF animations (Pillow), written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..display import to_uint8, tonemap
from .atomic import as_path, atomic_write


def _check_suffix(path: Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise ValueError(f"path must end in {suffix}, got {str(path)!r}")


def _display_image(image, tonemap_args: dict, argument: str) -> np.ndarray:
    """Return a ``uint8`` picture: ``uint8`` input as it is, float input (linear HDR) tone-mapped."""
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[-1] == 1:
        arr = arr[..., 0]
    if arr.dtype == np.uint8:
        if tonemap_args:
            raise ValueError(f"{argument} is uint8 (already a display image); tone-mapping arguments "
                             f"{sorted(tonemap_args)} do not apply to it")
        if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[-1] in (3, 4))):
            raise ValueError(f"{argument} must have shape (H, W), (H, W, 3) or (H, W, 4), got {arr.shape}")
        return np.ascontiguousarray(arr)
    if not np.issubdtype(arr.dtype, np.floating):
        raise TypeError(f"{argument} must be a float (linear HDR) or uint8 array, got dtype {arr.dtype}")
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[-1] == 3)):
        raise ValueError(f"{argument} must have shape (H, W) or (H, W, 3), got {arr.shape}")
    if min(arr.shape[:2]) < 1:
        raise ValueError(f"{argument} must have at least one pixel, got shape {arr.shape}")
    return to_uint8(tonemap(arr, **tonemap_args))


def png_bytes(image, **tonemap_args) -> bytes:
    """A picture encoded as PNG in memory (the same conversions as :func:`write_png`)."""
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(_display_image(image, tonemap_args, "image")).save(buffer, format="PNG")
    return buffer.getvalue()


def write_png(path, image, **tonemap_args) -> Path:
    """Write a picture as PNG, tone-mapping it first when it is linear HDR.

    Parameters
    ----------
    path : str or os.PathLike
        Ends in ``.png``; its folder is created if missing.
    image : array_like
        Floats: linear HDR, ``(H, W)`` or ``(H, W, 3)``, passed through
        :func:`warp_mas.display.tonemap`. ``uint8``: a display image written as it is,
        ``(H, W)``, ``(H, W, 3)`` or ``(H, W, 4)``.
    **tonemap_args
        ``exposure``, ``curve``, ``gamma`` for :func:`~warp_mas.display.tonemap` (floats only).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from PIL import Image

    path = as_path(path)
    _check_suffix(path, ".png")
    pixels = _display_image(image, tonemap_args, "image")
    picture = Image.fromarray(pixels)
    with atomic_write(path) as handle:
        picture.save(handle, format="PNG")
    return path


def write_gif(path, frames: Sequence, fps: float = 12.0, *, loop: int = 0, **tonemap_args) -> Path:
    """Write frames as an animated GIF.

    Parameters
    ----------
    path : str or os.PathLike
        Ends in ``.gif``; its folder is created if missing.
    frames : sequence of array_like
        All the same shape; each is linear HDR (floats, tone-mapped with the same arguments, so
        brightness is comparable across frames) or ``uint8`` display images.
    fps : float, optional
        Frames per second (GIF stores delays in 1/100 s, so it is rounded).
    loop : int, optional
        Times to loop; 0 loops forever.
    **tonemap_args
        ``exposure``, ``curve``, ``gamma`` for :func:`~warp_mas.display.tonemap` (floats only).

    Returns
    -------
    pathlib.Path
        The file written.

    Notes
    -----
    Pillow quantises each frame to a 256-colour palette, and merges consecutive identical
    frames into one longer frame.
    """
    from PIL import Image

    path = as_path(path)
    _check_suffix(path, ".gif")
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not (0 < fps <= 100):
        raise ValueError(f"fps must be a number in (0, 100], got {fps!r}")
    if isinstance(loop, bool) or not isinstance(loop, (int, np.integer)) or loop < 0:
        raise ValueError(f"loop must be an int >= 0, got {loop!r}")
    frames = list(frames)
    if not frames:
        raise ValueError("frames must hold at least one frame, got []")
    pixels = [_display_image(frame, tonemap_args, f"frames[{k}]") for k, frame in enumerate(frames)]
    for k, frame in enumerate(pixels):
        if frame.shape != pixels[0].shape:
            raise ValueError(f"frames must all have the same shape; frames[0] is {pixels[0].shape}, "
                             f"frames[{k}] is {frame.shape}")
    pictures = [Image.fromarray(p).convert("RGB") for p in pixels]
    duration_ms = max(10, int(round(1000.0 / float(fps) / 10.0)) * 10)
    with atomic_write(path) as handle:
        pictures[0].save(handle, format="GIF", save_all=True, append_images=pictures[1:],
                         duration=duration_ms, loop=int(loop))
    return path
