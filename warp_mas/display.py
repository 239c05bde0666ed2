"""Turning linear HDR shading into pictures: tone mapping, slices of volumes, montages.

Everything here is plain NumPy (plus Pillow for labels), safe with NaN and inf, and returns new
arrays. Shading is linear HDR RGB (values may exceed 1); these are display copies only.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

CURVES = ("aces", "reinhard", "clamp")

#: The tone curve of previews: linear with a clamp keeps the paper's meaning (white lit, grey
#: penumbra, black umbra, colour where the light is tinted).
PREVIEW_CURVE = "clamp"
PREVIEW_GAMMA = 1.0

#: Automatic exposure maps this percentile of the brightest channel of the lit pixels...
AUTO_PERCENTILE = 99.0
#: ...to this display value: fully lit reads as a light "paper" white, and brighter light
#: (lights that add up, highlights) keeps some headroom above it before it clips.
PAPER_WHITE = 0.78

#: Previews are enlarged (nearest neighbour, by a whole factor) until the longer side is at least this.
PREVIEW_MIN_SIZE = 512

#: Linear values are clipped to this (in float64) before the curve, so that huge or infinite
#: inputs map to white instead of overflowing the rational curves into NaN.
_MAX_LINEAR = 1.0e30

#: Exposures are limited to this many stops either way (``2 ** 64`` is already absurd).
_MAX_EXPOSURE = 64.0


def _check_number(value, argument: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{argument} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{argument} must be finite, got {value!r}")
    return value


def aces_narkowicz(x: np.ndarray) -> np.ndarray:
    """ACES filmic curve, Krzysztof Narkowicz's rational fit, clipped to ``[0, 1]``.

    ``f(x) = x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14)``; increasing for ``x >= 0``.
    """
    return np.clip(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) for linear values in ``[0, 1]``."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def tonemap(hdr, exposure: float = 0.0, curve: str = "aces", gamma: float | str | None = 2.2) -> np.ndarray:
    """Map linear HDR values to display values in ``[0, 1]``.

    Parameters
    ----------
    hdr : array_like
        Linear values of any shape (``(H, W, 3)`` RGB, ``(H, W)`` grey, a volume...).
        Negative values and NaN map to 0, ``+inf`` to 1.
    exposure : float, optional
        In stops, within ``[-64, 64]``: the linear values are multiplied by ``2 ** exposure``
        before the curve.
    curve : {"aces", "reinhard", "clamp"}, optional
        ``"aces"``: the Narkowicz fit of the ACES filmic curve; ``"reinhard"``: ``x / (1 + x)``;
        ``"clamp"``: clip to ``[0, 1]``.
    gamma : float, "srgb" or None, optional
        Display encoding after the curve: ``y ** (1 / gamma)``, the sRGB transfer function, or
        none (``None`` or ``1``).

    Returns
    -------
    ndarray of float32
        Same shape as ``hdr``, every value in ``[0, 1]``, non-decreasing in ``hdr``.
    """
    exposure = _check_number(exposure, "exposure")
    if abs(exposure) > _MAX_EXPOSURE:
        raise ValueError(f"exposure must be in [-{_MAX_EXPOSURE:g}, {_MAX_EXPOSURE:g}] stops, got {exposure!r}")
    if curve not in CURVES:
        raise ValueError(f"curve must be one of {CURVES}, got {curve!r}")
    gamma = _check_gamma(gamma)

    x = np.asarray(hdr, dtype=np.float64)
    x = np.nan_to_num(x, nan=0.0, posinf=_MAX_LINEAR, neginf=0.0)
    x = np.clip(x * 2.0**exposure, 0.0, _MAX_LINEAR)
    if curve == "aces":
        y = aces_narkowicz(x)
    elif curve == "reinhard":
        y = x / (1.0 + x)
    else:
        y = np.clip(x, 0.0, 1.0)
    if gamma == "srgb":
        y = srgb_encode(y)
    elif gamma is not None and gamma != 1.0:
        y = np.power(y, 1.0 / gamma)
    return np.clip(y, 0.0, 1.0).astype(np.float32)


def _check_gamma(gamma):
    if isinstance(gamma, str):
        if gamma != "srgb":
            raise ValueError(f"gamma must be a number > 0, 'srgb' or None, got {gamma!r}")
        return gamma
    if gamma is not None:
        gamma = _check_number(gamma, "gamma")
        if gamma <= 0.0:
            raise ValueError(f"gamma must be a number > 0, 'srgb' or None, got {gamma!r}")
    return gamma


def _decode(display: float, gamma) -> float:
    """The linear value that ``gamma`` encodes as ``display``."""
    if gamma == "srgb":
        return display / 12.92 if display <= 0.04045 else ((display + 0.055) / 1.055) ** 2.4
    if gamma is None or gamma == 1.0:
        return display
    return display ** float(gamma)


def auto_exposure(hdr, *, gamma: float | str | None = PREVIEW_GAMMA, percentile: float = AUTO_PERCENTILE,
                  white: float = PAPER_WHITE, mask=None) -> float:
    """The exposure (in stops) that shows a shading with its lit level at ``white``.

    The brightest channel of each pixel is taken (so a green light is exposed by its green, and
    no channel of the lit level clips); the ``percentile`` of it over the pixels that receive
    light (``> 0``; within ``mask`` if given) is mapped to the display value ``white`` under
    the clamp curve and ``gamma``.

    Parameters
    ----------
    hdr : array_like, shape ``(..., 3)`` or grey
        Linear shading.
    gamma : float, "srgb" or None, optional
        The display encoding the exposure is meant for (as in :func:`tonemap`).
    percentile : float, optional
        In ``(0, 100]``.
    white : float, optional
        In ``(0, 1]``: the display value the percentile is shown at.
    mask : array_like of bool, optional
        Pixels to measure (shape of ``hdr`` without its channel axis); default all.

    Returns
    -------
    float
        Stops, within ``[-64, 64]``; 0 when nothing is lit.
    """
    gamma = _check_gamma(gamma)
    percentile = _check_number(percentile, "percentile")
    white = _check_number(white, "white")
    if not 0.0 < percentile <= 100.0:
        raise ValueError(f"percentile must be in (0, 100], got {percentile!r}")
    if not 0.0 < white <= 1.0:
        raise ValueError(f"white must be in (0, 1], got {white!r}")
    x = np.nan_to_num(np.asarray(hdr, np.float64), nan=0.0, posinf=_MAX_LINEAR, neginf=0.0)
    peak = x.max(axis=-1) if x.ndim >= 3 and x.shape[-1] in (3, 4) else x
    if mask is not None:
        peak = peak[np.broadcast_to(np.asarray(mask, bool), peak.shape)]
    lit = peak[peak > 0]
    if lit.size == 0:
        return 0.0
    level = float(np.percentile(lit, percentile))
    if not level > 0:
        return 0.0
    return float(np.clip(np.log2(_decode(white, gamma) / level), -_MAX_EXPOSURE, _MAX_EXPOSURE))


def to_uint8(img) -> np.ndarray:
    """Quantise display values in ``[0, 1]`` to ``uint8`` (round to nearest; NaN -> 0).

    A ``uint8`` array is returned unchanged (as a C-contiguous array). Floats outside
    ``[0, 1]`` are clipped: tone-map HDR values first (:func:`tonemap`).
    """
    arr = np.asarray(img)
    if arr.dtype == np.uint8:
        return np.ascontiguousarray(arr)
    if arr.dtype == np.bool_:
        return np.ascontiguousarray(arr.astype(np.uint8) * 255)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(f"img must be a float or uint8 array, got dtype {arr.dtype}")
    x = np.nan_to_num(arr.astype(np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    return np.ascontiguousarray(np.floor(np.clip(x, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8))


def _check_volume(volume) -> np.ndarray:
    vol = np.asarray(volume)
    if vol.ndim == 4 and vol.shape[-1] not in (3, 4):
        raise ValueError(f"volume must have shape (nz, ny, nx), (nz, ny, nx, 3) or (nz, ny, nx, 4), got {vol.shape}")
    if vol.ndim not in (3, 4):
        raise ValueError(f"volume must have shape (nz, ny, nx), (nz, ny, nx, 3) or (nz, ny, nx, 4), got {vol.shape}")
    return vol


def _check_axis(axis) -> int:
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)) or not -3 <= int(axis) <= 2:
        raise ValueError(f"axis must be 0 (z), 1 (y) or 2 (x), got {axis!r}")
    return int(axis) % 3


def slice_view(volume, axis: int = 0, index: int | None = None) -> np.ndarray:
    """One 2D slice of a 3D volume, as a new C-contiguous array.

    Parameters
    ----------
    volume : array_like, shape ``(nz, ny, nx)`` or ``(nz, ny, nx, C)``
        A shading volume (``C = 3``) or a scalar volume.
    axis : {0, 1, 2}, optional
        The axis held fixed: 0 gives a ``(ny, nx)`` image at a depth ``z``, 1 a ``(nz, nx)``
        image, 2 a ``(nz, ny)`` image.
    index : int, optional
        Which slice; negative counts from the end; default the middle one (``n // 2``).

    Returns
    -------
    ndarray
        Shape ``(rows, cols)`` or ``(rows, cols, C)``, same dtype as ``volume``.
    """
    vol = _check_volume(volume)
    axis = _check_axis(axis)
    n = vol.shape[axis]
    if index is None:
        index = n // 2
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not -n <= int(index) < n:
        raise ValueError(f"index must be an int in [{-n}, {n}) for axis {axis} of a volume of shape {vol.shape}, got {index!r}")
    return np.ascontiguousarray(np.take(vol, int(index), axis=axis))


def slice_indices(n: int, count: int) -> np.ndarray:
    """``min(count, n)`` distinct slice indices spread evenly over ``0 .. n - 1``, first and last included."""
    count = min(int(count), int(n))
    if count == 1:
        return np.array([n // 2])
    return np.floor(np.linspace(0.0, n - 1.0, count) + 0.5).astype(np.int64)


def slice_grid(volume, axis: int = 0, count: int = 9, *, columns: int | None = None, gap: int = 1,
               fill: float = 0.0) -> np.ndarray:
    """A montage of evenly spaced slices of a volume, in reading order.

    Parameters
    ----------
    volume : array_like, shape ``(nz, ny, nx)`` or ``(nz, ny, nx, C)``
    axis : {0, 1, 2}, optional
        The axis the slices cut (see :func:`slice_view`).
    count : int, optional
        How many slices, at most the number along ``axis``; they include the first and last.
    columns : int, optional
        Tiles per row; default ``ceil(sqrt(count))``.
    gap : int, optional
        Pixels of ``fill`` between tiles.
    fill : float, optional
        Value of the gaps and of the unused tiles in the last row.

    Returns
    -------
    ndarray
        ``(rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap[, C])``, same dtype
        as ``volume``, where ``(h, w)`` is the shape of one slice.
    """
    vol = _check_volume(volume)
    axis = _check_axis(axis)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count must be an int >= 1, got {count!r}")
    if isinstance(gap, bool) or not isinstance(gap, (int, np.integer)) or gap < 0:
        raise ValueError(f"gap must be an int >= 0, got {gap!r}")
    indices = slice_indices(vol.shape[axis], count)
    count = len(indices)
    if columns is None:
        columns = math.ceil(math.sqrt(count))
    if isinstance(columns, bool) or not isinstance(columns, (int, np.integer)) or columns < 1:
        raise ValueError(f"columns must be an int >= 1, got {columns!r}")
    columns = min(int(columns), count)
    rows = math.ceil(count / columns)
    tiles = [np.take(vol, int(i), axis=axis) for i in indices]
    h, w = tiles[0].shape[:2]
    out = np.full((rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap) + tiles[0].shape[2:],
                  fill, dtype=vol.dtype)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, columns)
        out[r * (h + gap): r * (h + gap) + h, c * (w + gap): c * (w + gap) + w] = tile
    return out


def upscale_nearest(img, factor: int) -> np.ndarray:
    """Enlarge an image by an integer factor, each pixel becoming a ``factor x factor`` block.

    Parameters
    ----------
    img : array_like, shape ``(H, W)`` or ``(H, W, C)``
    factor : int
        At least 1.

    Returns
    -------
    ndarray
        ``(H * factor, W * factor[, C])``, same dtype.
    """
    arr = np.asarray(img)
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise ValueError(f"factor must be an int >= 1, got {factor!r}")
    if arr.ndim not in (2, 3):
        raise ValueError(f"img must have shape (H, W) or (H, W, C), got {arr.shape}")
    return np.ascontiguousarray(np.repeat(np.repeat(arr, int(factor), axis=0), int(factor), axis=1))


def enlarge_factor(shape, min_size: int = PREVIEW_MIN_SIZE) -> int:
    """The smallest whole factor that makes the longer side of an image of ``shape`` at least
    ``min_size`` pixels (1 if it already is)."""
    side = max(int(n) for n in tuple(shape)[:2])
    return max(1, -(-int(min_size) // max(side, 1)))


def fit(image, target: int = 256) -> np.ndarray:
    """Resize a display image by a whole factor so that its longer side is about ``target``
    pixels: nearest-neighbour enlargement (cells stay crisp squares) or strided reduction."""
    img = np.asarray(image)
    side = max(img.shape[:2])
    if side < target:
        factor = max(1, target // side)
        return upscale_nearest(img, factor) if factor > 1 else img
    step = max(1, int(round(side / target)))
    return np.ascontiguousarray(img[::step, ::step]) if step > 1 else img


def resolve_exposure(hdr, exposure="auto", *, gamma=PREVIEW_GAMMA, mask=None) -> float:
    """``exposure`` in stops, or :func:`auto_exposure` of ``hdr`` for ``"auto"`` (or ``None``)."""
    if exposure is None or (isinstance(exposure, str) and exposure == "auto"):
        return auto_exposure(hdr, gamma=gamma, mask=mask)
    if isinstance(exposure, str):
        raise ValueError(f"exposure must be a number of stops or 'auto', got {exposure!r}")
    return _check_number(exposure, "exposure")


def _material_labels(objects: np.ndarray) -> np.ndarray:
    """Per cell, an index of its material among the grid's distinct non-empty materials; -1 empty."""
    flat = objects.reshape(-1, 3)
    inside = flat.max(axis=1) > 0
    labels = np.full(flat.shape[0], -1, np.int64)
    if inside.any():
        _, inverse = np.unique(flat[inside], axis=0, return_inverse=True)
        labels[inside] = inverse.reshape(-1)
    return labels.reshape(objects.shape[:2])


def _resize(img: np.ndarray, factor: int, step: int) -> np.ndarray:
    if factor > 1:
        return upscale_nearest(img, factor)
    return np.ascontiguousarray(img[::step, ::step]) if step > 1 else img


def _outline_mask(labels: np.ndarray, width: int) -> np.ndarray:
    """Pixels of an object that lie within ``width`` pixels of a pixel with another label."""
    edge = np.zeros(labels.shape, bool)
    for shift in range(1, width + 1):
        for axis in (0, 1):
            a = labels
            b = np.roll(labels, shift, axis=axis)
            c = np.roll(labels, -shift, axis=axis)
            differs = (a != b) | (a != c)
            edge |= differs
    return edge & (labels >= 0)


def picture(hdr, exposure="auto", target: int | None = 256, objects=None, alpha: float = 0.6, *, lights=None,
            light_colors=None, colors=None, outline: bool = True, curve: str = PREVIEW_CURVE,
            gamma=PREVIEW_GAMMA, min_size: int | None = None) -> np.ndarray:
    """A 2D shading as a display picture: tone-mapped, its objects drawn, its lights marked.

    Parameters
    ----------
    hdr : array_like, shape ``(H, W, 3)`` or ``(H, W)``
        Linear shading.
    exposure : float or "auto", optional
        Stops, or ``"auto"`` (:func:`auto_exposure` over the cells outside the objects: the
        lit level shows at :data:`PAPER_WHITE`).
    target : int or None, optional
        Resize by a whole factor to a longer side of about this many pixels (:func:`fit`);
        ``None``: one pixel per cell. Ignored when ``min_size`` is given.
    objects : array_like, shape ``(H, W, 3)``, optional
        The absorption grid. Opaque cells are painted in their colour, semi-opaque cells
        blended over the shading with opacity ``alpha``; each object gets a dark outline.
    alpha : float, optional
        Opacity of semi-opaque objects, in ``[0, 1]``.
    lights : array_like, shape ``(n, 2)``, optional
        Light positions ``(y, x)`` in grid coordinates, drawn as discs
        (:func:`warp_mas.annotate.mark_lights`) in ``light_colors``.
    colors : array_like, shape ``(H, W, 3)``, optional
        Display colours of the object cells; default
        :func:`warp_mas.palette.material_tint` for semi-opaque cells and the paper's green
        (:data:`warp_mas.palette.OPAQUE_2D`) for opaque ones.
    outline : bool, optional
        Draw the objects' outlines.
    curve, gamma : optional
        As for :func:`tonemap`; default linear with a clamp, gamma 2.2.
    min_size : int, optional
        Enlarge by the smallest whole factor that makes the longer side at least this
        (:func:`enlarge_factor`); the CLI uses :data:`PREVIEW_MIN_SIZE`.

    Returns
    -------
    ndarray of uint8, shape ``(h, w, 3)``
    """
    from .palette import OPAQUE_2D, material_tint

    hdr = np.asarray(hdr)
    if hdr.ndim not in (2, 3) or (hdr.ndim == 3 and hdr.shape[-1] not in (1, 3)):
        raise ValueError(f"hdr must have shape (H, W) or (H, W, 3), got {hdr.shape}")
    alpha = _check_number(alpha, "alpha")
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")
    grid = None
    if objects is not None:
        grid = np.asarray(objects, np.float64)
        if grid.shape != hdr.shape[:2] + (3,):
            raise ValueError(f"objects must have shape {hdr.shape[:2] + (3,)} (the shading's), got {grid.shape}")
    gamma = _check_gamma(gamma)
    free = None if grid is None else grid.max(axis=-1) <= 0
    stops = resolve_exposure(hdr, exposure, gamma=gamma, mask=free)
    img = tonemap(hdr, exposure=stops, curve=curve, gamma=gamma).astype(np.float64)
    if img.ndim == 2 or img.shape[-1] == 1:
        img = np.repeat(img.reshape(img.shape[:2])[..., None], 3, axis=-1)

    labels = None
    if grid is not None:
        if colors is None:
            fill = material_tint(grid)
            fill[grid.min(axis=-1) >= 1.0] = OPAQUE_2D
        else:
            fill = np.asarray(colors, np.float64)
            if fill.shape != grid.shape:
                raise ValueError(f"colors must have shape {grid.shape}, got {fill.shape}")
        solid = grid.min(axis=-1) >= 1.0
        inside = ~free
        weight = np.where(solid, 1.0, np.where(inside, alpha, 0.0))[..., None]
        img = (1.0 - weight) * img + weight * np.clip(fill, 0.0, 1.0)
        labels = _material_labels(grid) if outline else None

    if min_size is not None:
        factor, step = enlarge_factor(img.shape, min_size), 1
    elif target is None:
        factor, step = 1, 1
    else:
        side = max(img.shape[:2])
        factor = max(1, int(target) // side) if side < target else 1
        step = 1 if side < target else max(1, int(round(side / target)))
    out = _resize(img, factor, step)
    if labels is not None:
        big = _resize(labels, factor, step)
        edge = _outline_mask(big, 1 if factor <= 2 else 2)
        # A dark outline, or a light one where the object lies in the dark (umbra).
        luminance = out @ np.array([0.2126, 0.7152, 0.0722])
        line = np.where((luminance > 0.3)[..., None], 0.3 * out, 0.3 * out + 0.55)
        out = np.where(edge[..., None], line, out)
    out = to_uint8(out)
    if lights is not None:
        from .annotate import mark_lights

        out = mark_lights(out, lights, light_colors, scale=factor / step)
    return out


def _as_rgb8(img, k: int) -> np.ndarray:
    arr = to_uint8(img)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=-1)
    elif arr.ndim == 3 and arr.shape[-1] == 1:
        arr = np.repeat(arr, 3, axis=-1)
    elif arr.ndim == 3 and arr.shape[-1] == 4:
        arr = arr[..., :3]
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise ValueError(f"images[{k}] must have shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got {np.shape(img)}")
    return arr


def side_by_side(images: Sequence, labels: Sequence[str] | None = None, gap: int = 4, *,
                 background: int = 0, text_color: int = 255) -> np.ndarray:
    """Place images in one row, top-aligned, with optional labels above them.

    Parameters
    ----------
    images : sequence of array_like
        Display images: ``uint8``, or floats in ``[0, 1]`` (tone-map HDR first). Grey images
        become RGB; an alpha channel is dropped.
    labels : sequence of str, optional
        One per image, drawn in a scalable sans-serif font (:func:`warp_mas.annotate.font`)
        sized to the narrowest image, in a strip above the row.
    gap : int, optional
        Pixels between images (and around the labels).
    background, text_color : int, optional
        Grey levels (0-255) of the background and of the label text.

    Returns
    -------
    ndarray of uint8, shape ``(H, W, 3)``
        ``W`` is the sum of the widths plus the gaps; ``H`` the tallest image plus the label
        strip, if any.
    """
    images = list(images)
    if not images:
        raise ValueError("images must hold at least one image, got []")
    if isinstance(gap, bool) or not isinstance(gap, (int, np.integer)) or gap < 0:
        raise ValueError(f"gap must be an int >= 0, got {gap!r}")
    if labels is not None:
        labels = [str(label) for label in labels]
        if len(labels) != len(images):
            raise ValueError(f"labels must hold one label per image ({len(images)}), got {len(labels)}")
    tiles = [_as_rgb8(img, k) for k, img in enumerate(images)]
    height = max(t.shape[0] for t in tiles)
    width = sum(t.shape[1] for t in tiles) + gap * (len(tiles) - 1)

    strip = 0
    font = None
    if labels is not None:
        from .annotate import font as scalable_font
        from .annotate import MIN_FONT_PX

        size = max(MIN_FONT_PX, int(round(min(t.shape[1] for t in tiles) / 26)))
        font = scalable_font(size)
        text_h = max(max(_text_height(font, label) for label in labels), size)
        strip = text_h + 2 * max(gap, 2)

    out = np.full((strip + height, width, 3), background, dtype=np.uint8)
    x = 0
    for tile in tiles:
        out[strip: strip + tile.shape[0], x: x + tile.shape[1]] = tile
        x += tile.shape[1] + gap

    if labels is not None:
        from PIL import Image, ImageDraw

        canvas = Image.fromarray(out)  # (H, W, 3) uint8 is RGB
        draw = ImageDraw.Draw(canvas)
        x = 0
        for tile, label in zip(tiles, labels):
            draw.text((x + 1, max(gap, 2)), label, fill=(text_color,) * 3, font=font)
            x += tile.shape[1] + gap
        out = np.asarray(canvas, dtype=np.uint8).copy()
    return out


def _text_height(font, text: str) -> int:
    left, top, right, bottom = font.getbbox(text or " ")
    return max(int(bottom), 1)



def preview(shading, exposure: float = 0.0, size: int = 512) -> np.ndarray:
    """A tone-mapped picture of a shading: a 2D grid enlarged (nearest) to about ``size`` pixels,
    a 3D volume as a montage of 9 z-slices (bottom to top, in reading order).

    Parameters
    ----------
    shading : array_like, ``(ny, nx, 3)`` or ``(nz, ny, nx, 3)``
        Linear HDR RGB.
    exposure : float, optional
        In stops.
    size : int, optional
        Target of the longer side of a 2D picture, in pixels.

    Returns
    -------
    ndarray of float
        Display-referred RGB in ``[0, 1]`` (``to_uint8`` makes bytes of it).
    """
    hdr = np.asarray(shading)
    if hdr.ndim == 4:
        return tonemap(slice_grid(hdr, axis=0, count=9), exposure=exposure)
    if hdr.ndim != 3 or hdr.shape[-1] != 3:
        raise ValueError(f"shading must have shape (ny, nx, 3) or (nz, ny, nx, 3), got {hdr.shape}")
    image = tonemap(hdr, exposure=exposure)
    factor = max(1, int(size) // max(image.shape[:2]))
    return upscale_nearest(image, factor) if factor > 1 else image
