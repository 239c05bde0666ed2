"""Marks drawn on display pictures: labels in a scalable font, light markers, colour bars and
scale bars. Pillow is imported only when something is drawn.

Every function takes and returns ``uint8`` RGB pictures ``(H, W, 3)``; inputs are not modified.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["font", "font_size_for", "label_strip", "mark_lights", "color_bar", "scale_bar", "colormap"]

#: Smallest label size in pixels; labels grow with the picture (see :func:`font_size_for`).
MIN_FONT_PX = 14


@lru_cache(maxsize=32)
def font(size: int):
    """A scalable sans-serif font of ``size`` pixels: DejaVu Sans where matplotlib's copy or a
    system copy is found, else Pillow's own scalable default font."""
    from PIL import ImageFont

    size = max(int(size), 1)
    for path in _dejavu_paths():
        try:
            return ImageFont.truetype(path, size)
        except OSError:
            continue
    return ImageFont.load_default(size=size)


def _dejavu_paths() -> list[str]:
    import importlib.util
    from pathlib import Path

    paths = []
    spec = importlib.util.find_spec("matplotlib")
    if spec is not None and spec.submodule_search_locations:  # found without importing matplotlib
        for root in spec.submodule_search_locations:
            paths.append(str(Path(root) / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf"))
    paths.append("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf")
    return [p for p in paths if Path(p).is_file()]


def font_size_for(width: int) -> int:
    """A label size that stays legible on a picture ``width`` pixels wide (about 1/32 of it)."""
    return max(MIN_FONT_PX, int(round(width / 32)))


def _check_rgb8(picture, name: str = "picture") -> np.ndarray:
    arr = np.asarray(picture)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must be a uint8 RGB picture (H, W, 3), got dtype {arr.dtype}, shape {arr.shape}")
    return arr


def label_strip(width: int, text: str, size: int, *, background=(0, 0, 0), color=(255, 255, 255)) -> np.ndarray:
    """A ``width``-pixel-wide strip holding one line of ``text`` (cut to fit), left-aligned."""
    from PIL import Image, ImageDraw

    f = font(size)
    pad = max(2, size // 4)
    height = size + 2 * pad
    canvas = Image.new("RGB", (max(int(width), 1), height), tuple(background))
    draw = ImageDraw.Draw(canvas)
    text = str(text)
    while text and draw.textlength(text, font=f) > width - 2 * pad:
        text = text[:-2] + "\u2026" if len(text) > 2 else ""
    draw.text((pad, pad), text, fill=tuple(color), font=f)
    return np.asarray(canvas, dtype=np.uint8).copy()


def mark_lights(picture, positions, colors=None, *, scale: float = 1.0, radius: int | None = None) -> np.ndarray:
    """Draw each light as a small disc in its colour with a dark ring.

    Parameters
    ----------
    picture : ndarray of uint8, shape ``(H, W, 3)``
    positions : array_like, shape ``(n, 2)``
        Light positions ``(y, x)`` in grid coordinates; pixel ``(y, x) * scale``.
    colors : array_like, shape ``(n, 3)``, optional
        Light colours (linear RGB); each disc is its colour brought to full brightness, white
        lights pale yellow so that they show on a white floor. Default white.
    scale : float
        Pixels per cell.
    radius : int, optional
        Disc radius in pixels; default 6, or 4 for more than 12 lights.
    """
    from PIL import Image, ImageDraw

    arr = _check_rgb8(picture)
    positions = np.asarray(positions, np.float64).reshape(-1, 2)
    colors = np.ones((len(positions), 3)) if colors is None else np.asarray(colors, np.float64).reshape(-1, 3)
    if radius is None:
        radius = 4 if len(positions) > 12 else 6
    canvas = Image.fromarray(arr)
    draw = ImageDraw.Draw(canvas)
    for (y, x), c in zip(positions, colors):
        c = c / max(float(c.max()), 1e-6)
        if c.min() > 0.95:  # a white light
            c = np.array([1.0, 0.92, 0.45])
        fill = tuple(int(round(v * 255)) for v in np.clip(c, 0.0, 1.0))
        cx, cy = x * scale, y * scale
        draw.ellipse([cx - radius, cy - radius, cx + radius, cy + radius], fill=fill, outline=(20, 20, 20),
                     width=max(1, radius // 3))
    return np.asarray(canvas, dtype=np.uint8).copy()


def colormap(values, name: str = "diverging") -> np.ndarray:
    """Colours for values in ``[0, 1]`` (``[-1, 1]`` for ``"diverging"``), as ``uint8`` RGB.

    ``"diverging"``: blue (-1), white (0), red (+1), for signed maps (gradients, differences).
    ``"heat"``: black, red, yellow, white, for magnitudes.
    """
    v = np.nan_to_num(np.asarray(values, np.float64))
    if name == "diverging":
        t = np.clip(v, -1.0, 1.0)[..., None]
        blue, white, red = np.array([0.13, 0.35, 0.80]), np.ones(3), np.array([0.80, 0.15, 0.12])
        rgb = np.where(t < 0, white + (blue - white) * (-t), white + (red - white) * t)
    elif name == "heat":
        t = np.clip(v, 0.0, 1.0)
        rgb = np.stack([np.clip(3 * t, 0, 1), np.clip(3 * t - 1, 0, 1), np.clip(3 * t - 2, 0, 1)], axis=-1)
    else:
        raise ValueError(f"colormap name must be 'diverging' or 'heat', got {name!r}")
    return np.floor(rgb * 255.0 + 0.5).astype(np.uint8)


def color_bar(picture, vmin: float, vmax: float, *, name: str = "diverging", label: str = "",
              ticks: int = 5) -> np.ndarray:
    """The picture with a vertical colour bar on its right, ticks labelled ``vmin`` .. ``vmax``.

    ``name`` is the :func:`colormap` the picture was drawn with: ``"diverging"`` spans
    ``[-1, 1]`` from ``vmin`` to ``vmax`` (make them symmetric), ``"heat"`` spans ``[0, 1]``.
    """
    from PIL import Image, ImageDraw

    arr = _check_rgb8(picture)
    h, w = arr.shape[:2]
    size = font_size_for(max(w, 2 * h // 3))
    f = font(size)
    bar_w = max(12, size)
    values = np.linspace(1.0, -1.0 if name == "diverging" else 0.0, h)
    bar = np.repeat(colormap(values, name)[:, None, :], bar_w, axis=1)
    labels = [f"{v:.3g}" for v in np.linspace(vmax, vmin, ticks)]
    text_w = int(max(f.getlength(t) for t in labels + [label])) + size
    pad = max(4, size // 2)
    out = np.full((h, w + pad + bar_w + text_w, 3), 255, np.uint8)
    out[:, :w] = arr
    out[:, w + pad: w + pad + bar_w] = bar
    canvas = Image.fromarray(out)
    draw = ImageDraw.Draw(canvas)
    x0 = w + pad + bar_w
    draw.rectangle([w + pad, 0, x0 - 1, h - 1], outline=(0, 0, 0))
    for k, text in enumerate(labels):
        y = k * (h - 1) / max(ticks - 1, 1)
        draw.line([x0, y, x0 + size // 3, y], fill=(0, 0, 0))
        ty = min(max(y - size / 2, 0), h - size - 2)
        draw.text((x0 + size // 2, ty), text, fill=(0, 0, 0), font=f)
    if label:
        draw.text((x0 + size // 2, h // 2 - size // 2), label, fill=(0, 0, 0), font=f)
    return np.asarray(canvas, dtype=np.uint8).copy()


def scale_bar(picture, pixels_per_unit: float, unit: str = "cells", *, corner: str = "bottom-left") -> np.ndarray:
    """Draw a scale bar about a fifth of the picture wide, rounded to 1, 2 or 5 times a power
    of ten ``unit``, with its length written above it (white with a dark outline)."""
    from PIL import Image, ImageDraw

    arr = _check_rgb8(picture)
    h, w = arr.shape[:2]
    if not (pixels_per_unit > 0 and math.isfinite(pixels_per_unit)):
        raise ValueError(f"pixels_per_unit must be a finite number > 0, got {pixels_per_unit!r}")
    want = 0.2 * w / pixels_per_unit
    power = 10.0 ** math.floor(math.log10(want))
    length = max(m * power for m in (1, 2, 5) if m * power <= want) if want >= power else power
    bar_px = length * pixels_per_unit
    size = font_size_for(w)
    f = font(size)
    margin = max(8, size // 2)
    x0 = margin if corner.endswith("left") else w - margin - bar_px
    y0 = h - margin - max(3, size // 4)
    canvas = Image.fromarray(arr)
    draw = ImageDraw.Draw(canvas)
    thick = max(3, size // 4)
    draw.rectangle([x0 - 1, y0 - 1, x0 + bar_px + 1, y0 + thick + 1], fill=(0, 0, 0))
    draw.rectangle([x0, y0, x0 + bar_px, y0 + thick], fill=(255, 255, 255))
    text = f"{length:g} {unit}"
    draw.text((x0, y0 - size - 4), text, fill=(255, 255, 255), font=f, stroke_width=2, stroke_fill=(0, 0, 0))
    return np.asarray(canvas, dtype=np.uint8).copy()
