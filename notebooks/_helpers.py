"""Display helpers shared by the notebooks: PNG/GIF output without matplotlib, small tables, and
``shrink`` for the notebooks' small mode. The pictures themselves (``picture``, ``fit``) come
from ``warp_mas.display``, as the command line's do.

Pictures go to the notebook as ``IPython.display.Image`` of PNG (or GIF) bytes encoded by Pillow:
no matplotlib import (about 0.5 s), nothing interactive, safe in headless runs.
"""

from __future__ import annotations

import io
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from warp_mas.display import fit, picture, side_by_side, to_uint8

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"

__all__ = ["ROOT", "SCENES", "fit", "gif_bytes", "montage", "picture", "png_bytes", "show", "show_gif", "shrink",
           "table", "timer"]


# -- pictures ---------------------------------------------------------------------------------


def png_bytes(image) -> bytes:
    """PNG bytes of a display image (``uint8``, or floats in ``[0, 1]``)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(to_uint8(image)).save(buffer, format="PNG")
    return buffer.getvalue()


def montage(images, labels=None, columns: int = 6, gap: int = 4) -> np.ndarray:
    """Display images in rows of ``columns`` (labels above each), as one ``uint8`` picture."""
    images = list(images)
    labels = list(labels) if labels is not None else None
    rows = []
    for start in range(0, len(images), columns):
        chunk = images[start:start + columns]
        row_labels = None if labels is None else labels[start:start + columns]
        rows.append(side_by_side(chunk, labels=row_labels, gap=gap))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    out = rows[0]
    for r in rows[1:]:
        out = np.concatenate([out, np.zeros((gap, width, 3), np.uint8), r], axis=0)
    return out


def show(*images, labels=None, gap: int = 4):
    """Show display images inline, side by side (with optional labels), as one PNG."""
    from IPython.display import Image, display

    if len(images) == 1 and labels is None:
        picture_ = images[0]
    else:
        picture_ = side_by_side(images, labels=labels, gap=gap)
    display(Image(data=png_bytes(picture_), format="png"))


def gif_bytes(frames, fps: float = 12.0, **tonemap_args) -> bytes:
    """An animated GIF of display frames (``uint8``) or linear HDR frames, written with
    ``warp_mas.io.write_gif`` to a temporary file and read back."""
    from warp_mas.io import write_gif

    with tempfile.TemporaryDirectory() as tmp:
        path = write_gif(Path(tmp) / "frames.gif", list(frames), fps=fps, **tonemap_args)
        return path.read_bytes()


def show_gif(frames, fps: float = 12.0, **tonemap_args):
    """Show frames inline as an animated GIF (an ``image/gif`` output)."""
    from IPython.display import Image, display

    display(Image(data=gif_bytes(frames, fps=fps, **tonemap_args), format="gif"))


# -- text -------------------------------------------------------------------------------------


def table(rows, headers):
    """Show a list of rows as a Markdown table (numbers formatted compactly)."""
    from IPython.display import Markdown, display

    def cell(v):
        if isinstance(v, float):
            if v == 0 or 1e-3 <= abs(v) < 1e5:
                return f"{v:.4g}"
            return f"{v:.3e}"
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            return f"{int(v):,}"
        return str(v)

    lines = ["| " + " | ".join(map(str, headers)) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    display(Markdown("\n".join(lines)))


@contextmanager
def timer(store: dict, key: str):
    """``with timer(times, "name"): ...`` stores the wall time of the block in ``times[key]``."""
    start = time.perf_counter()
    try:
        yield
    finally:
        store[key] = time.perf_counter() - start


# -- the small mode ---------------------------------------------------------------------------


def shrink(scene, factor: int = 1, max_lights: int | None = None):
    """A coarser copy of a scene, for quick runs: every ``factor``-wide block of cells becomes
    one cell, and at most ``max_lights`` of the lights (evenly chosen) are kept.

    The coarse absorption keeps the light an object lets through: a block's transmittance over
    one fine cell is averaged, then raised to the power ``factor`` (one coarse cell is ``factor``
    fine cells long), so opaque stays opaque, empty stays empty and a glass object keeps its
    tint. Light positions (and a 3D scene's camera) are scaled by ``1 / factor``. The object
    list is dropped (its coordinates no longer apply).
    """
    from warp_mas import PointLight, Scene

    factor = int(factor)
    lights = list(scene.lights)
    if max_lights is not None and len(lights) > max_lights:
        keep = np.unique(np.round(np.linspace(0, len(lights) - 1, int(max_lights))).astype(int))
        lights = [lights[k] for k in keep]
    if factor <= 1:
        return scene.replace(lights=lights)
    shape = scene.shape
    coarse = tuple(max(1, n // factor) for n in shape)
    fine = scene.absorption[tuple(slice(0, m * factor) for m in coarse)].astype(np.float64)
    blocks = fine.reshape(sum(((m, factor) for m in coarse), ()) + (3,))
    transmission = (1.0 - blocks).mean(axis=tuple(range(1, 2 * len(coarse), 2)))
    absorption = np.clip(1.0 - transmission ** factor, 0.0, 1.0).astype(np.float32)
    limit = np.array(coarse, np.float64) - 1e-3
    moved = [PointLight(position=tuple(np.clip(np.asarray(l.position) / factor, 0.0, limit)), color=l.color,
                        intensity=l.intensity, falloff=l.falloff) for l in lights]
    camera = None
    if scene.camera:
        camera = dict(scene.camera)
        for key in ("position", "look_at"):
            if key in camera:
                camera[key] = [float(v) / factor for v in camera[key]]
    return Scene(absorption=absorption, lights=moved, voxel_size=scene.voxel_size * factor, origin=scene.origin,
                 name=scene.name, render=dict(scene.render), camera=camera)

