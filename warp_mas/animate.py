"""Render a keyframed animation frame by frame with the incremental propagator.

:func:`animate` steps a scene's ``[[animation]]`` tracks (``warp_mas.animation``) through its
frames. The lights stay where they are, so one :class:`~warp_mas.incremental.Propagator` carries
the blackboard from frame to frame and recomputes only what each move can affect (see
``warp_mas.incremental``). It writes

* ``OUTDIR/<stem>_0000.exr``, ``<stem>_0001.exr``, ... -- each frame's shading
  (``warp_mas.io.exr.write_exr``: 2D single part, 3D one part per z-slice);
* ``OUTDIR/<stem>.gif`` -- a tone-mapped preview (2D: the whole grid; 3D: the camera view, or
  the middle slice across ``slice_axis`` with ``view="slice"``), enlarged to about 512 pixels; or one
  ``<stem>_0000.png``... per frame with ``preview="png"``;

and returns one record per frame: the work done and the time taken. If anything fails, the
files it wrote (and the folder, if it created it) are removed again.
"""

from __future__ import annotations

import os
import re
import time
from numbers import Integral
from pathlib import Path

import numpy as np

__all__ = ["animate", "format_frame", "PREVIEWS"]

#: Accepted values of ``preview``.
PREVIEWS = ("gif", "png", None)

#: Preview images are enlarged (nearest neighbour) until their longer side reaches about this.
PREVIEW_SIZE = 512


def _stem(scene, source) -> str:
    if source is not None:
        return Path(source).stem
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", str(scene.name)).strip("._") or "scene"
    return stem


def _frame_list(frames, count: int) -> list[int]:
    if frames is None:
        return list(range(count))
    if isinstance(frames, bool):
        raise TypeError(f"frames must be an int, a sequence of ints or None, got {frames!r}")
    if isinstance(frames, Integral):
        if not 1 <= frames <= count:
            raise ValueError(f"frames must be in [1, {count}] (the scene has {count} frames), got {frames!r}")
        return list(range(int(frames)))
    try:
        chosen = list(frames)
    except TypeError:
        raise TypeError(f"frames must be an int, a sequence of ints or None, got {frames!r}") from None
    if not chosen:
        raise ValueError("frames must name at least one frame, got []")
    for f in chosen:
        if isinstance(f, bool) or not isinstance(f, Integral):
            raise TypeError(f"frames must hold ints, got {f!r} in {frames!r}")
        if not 0 <= f < count:
            raise ValueError(f"frames must be in [0, {count - 1}] (the scene has {count} frames), got {f!r}")
    return [int(f) for f in chosen]


def _preview_image(shading: np.ndarray, slice_axis: int, exposure: float, view=None) -> np.ndarray:
    """The 2D shading, a 3D camera view (``view``: HDR image) or a 3D slice, tone-mapped."""
    from .display import slice_view, to_uint8, tonemap, upscale_nearest

    if view is not None:
        image = view
    else:
        image = shading if shading.ndim == 3 else slice_view(shading, axis=slice_axis)
    picture = to_uint8(tonemap(image, exposure=exposure))
    factor = max(1, PREVIEW_SIZE // max(picture.shape[:2]))
    return upscale_nearest(picture, factor) if factor > 1 else picture


def format_frame(record: dict) -> str:
    """One line about a frame record of :func:`animate`."""
    kind = "full" if record["full"] else "incremental"
    if record.get("reason") not in (None, "first"):
        kind += f" ({record['reason']})"
    line = (f"frame {record['frame']:4d}: {kind:<18} work {record['work']:>12,}")
    if record.get("work_ratio") is not None and not record["full"]:
        line += f" ({100 * record['work_ratio']:5.1f}% of full)"
    line += f", {record['changed_cells']:,} cells changed, {record['seconds']:.3f} s"
    if record.get("exr"):
        line += f" -> {record['exr']}"
    return line


def animate(scene, outdir, *, method: str | None = None, combine: str | None = None, samples: int | None = None,
            device=None, frames=None, write_exr: bool = True, preview: str | None = "gif", progress=None,
            memory_cap_bytes=None, exposure: float = 0.0, fps: float = 12.0, slice_axis: int = 0,
            view: str = "camera", threads: int | None = None) -> list[dict]:
    """Propagate every frame of an animated scene incrementally and write the frames.

    Parameters
    ----------
    scene : Scene or str or os.PathLike
        A scene with ``[[animation]]`` tracks (``scene.animation``), or the path of its TOML file.
        The first frame is a full propagation; later frames move the animated objects to their
        offsets at that frame (``warp_mas.animation.object_offsets``) and update the blackboard.
    outdir : str or os.PathLike
        Folder for the outputs, created if missing.
    method, combine, samples : optional
        As for :func:`warp_mas.propagate` (defaults from the scene's ``[render]`` table).
    device : str, optional
        Warp device.
    frames : int or sequence of int, optional
        The first ``frames`` frames, or these frame indices in this order; default every frame
        (``warp_mas.animation.frame_count``).
    write_exr : bool, optional
        Write ``<stem>_NNNN.exr`` per frame.
    preview : {"gif", "png", None}, optional
        ``<stem>.gif`` of all frames, ``<stem>_NNNN.png`` per frame, or no preview.
    progress : callable or True, optional
        Called with one line of text (:func:`format_frame`) per frame; ``True`` prints it.
    memory_cap_bytes : int, optional
        Passed to the :class:`~warp_mas.incremental.Propagator` (default: its own).
    exposure : float, optional
        Preview exposure in stops (the same for every frame).
    fps : float, optional
        GIF frame rate.
    slice_axis : int, optional
        For 3D scenes previewed with ``view="slice"``: the axis whose middle slice is shown.
    view : {"camera", "slice"}, optional
        What a 3D preview shows: the scene through its ``[camera]`` (or the default framing,
        ``warp_mas.render``), or the middle slice of the shading volume.
    threads : int, optional
        CPU threads, as for :func:`warp_mas.propagate`.

    Returns
    -------
    list of dict
        Per frame: ``frame``, ``full``, ``reason``, ``work``, ``work_ratio`` (to the last full
        propagation), ``steps``, ``rays``, ``cells``, ``changed_cells``, ``memory_bytes``,
        ``seconds`` (propagation), ``seconds_total`` (with the files) and ``exr`` (path or None).
        The preview is ``OUTDIR/<stem>.gif`` (or the per-frame PNGs).
    """
    from . import animation
    from .incremental import Propagator
    from .scene import Scene

    source = None
    if isinstance(scene, (str, os.PathLike)):
        from .scenefile import load_scene

        source = scene
        scene = load_scene(scene)
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene or the path of a scene file, got {type(scene).__name__}")
    if isinstance(outdir, bool) or not isinstance(outdir, (str, os.PathLike)):
        raise TypeError(f"outdir must be a str or os.PathLike, got {outdir!r}")
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise ValueError(f"outdir {str(outdir)!r} exists and is not a folder")
    if preview == "none":
        preview = None
    if preview not in PREVIEWS:
        raise ValueError(f"preview must be one of {PREVIEWS}, got {preview!r}")
    if not isinstance(write_exr, bool):
        raise TypeError(f"write_exr must be a bool, got {write_exr!r}")
    if progress is True:
        progress = print
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable, True or None, got {progress!r}")
    if view not in ("camera", "slice"):
        raise ValueError(f"view must be 'camera' or 'slice', got {view!r}")
    if isinstance(slice_axis, bool) or not isinstance(slice_axis, Integral) or not 0 <= slice_axis <= 2:
        raise ValueError(f"slice_axis must be 0, 1 or 2, got {slice_axis!r}")
    chosen = _frame_list(frames, animation.frame_count(scene))
    stem = _stem(scene, source)
    prop = Propagator(scene, method, combine, samples=samples, device=device, memory_cap_bytes=memory_cap_bytes,
                      threads=threads)
    if preview == "gif":
        from .io.preview import write_gif  # checked now, not after the last frame
    if write_exr:
        from .io.exr import write_exr as _write_exr
    if preview == "png":
        from .io.preview import write_png

    camera = None
    if scene.ndim == 3 and view == "camera" and preview is not None:
        from .render import Camera

        camera = Camera.from_scene(scene)
    created = not outdir.exists()
    written: list[Path] = []
    records: list[dict] = []
    images = []
    full_work = None
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        for frame in chosen:
            start = time.perf_counter()
            if scene.objects:
                for index, offset in enumerate(animation.object_offsets(scene, frame)):
                    prop.move_object(index, offset)
            result = prop.run()
            stats = result.stats
            if stats["full"]:
                full_work = stats["work"]
            exr_path = None
            if write_exr:
                exr_path = outdir / f"{stem}_{frame:04d}.exr"
                written.append(exr_path)
                _write_exr(exr_path, result)
            if preview is not None:
                view = None
                if camera is not None:
                    from .render import render_view

                    view = render_view(scene.replace(absorption=prop.absorption), result, camera, device=device,
                                       threads=threads)
                image = _preview_image(result.shading, slice_axis, exposure, view)
                if preview == "png":
                    png = outdir / f"{stem}_{frame:04d}.png"
                    written.append(png)
                    write_png(png, image)
                else:
                    images.append(image)
            record = {
                "frame": frame,
                "full": bool(stats["full"]),
                "reason": stats.get("reason"),
                "work": int(stats["work"]),
                "work_ratio": None if not full_work else stats["work"] / full_work,
                "steps": int(stats.get("steps", stats["work"])),
                "rays": int(stats.get("rays", 0)),
                "cells": int(stats.get("cells", 0)),
                "changed_cells": int(stats.get("changed_cells", 0)),
                "memory_bytes": int(stats.get("memory_bytes", 0)),
                "seconds": float(stats["seconds"]),
                "seconds_total": time.perf_counter() - start,
                "exr": None if exr_path is None else str(exr_path),
            }
            records.append(record)
            if progress is not None:
                progress(format_frame(record))
            del result
        if preview == "gif":
            gif = outdir / f"{stem}.gif"
            written.append(gif)
            write_gif(gif, images, fps=fps)
    except BaseException:
        for path in written:
            try:
                path.unlink()
            except OSError:
                pass
        if created:
            try:
                outdir.rmdir()
            except OSError:
                pass
        raise
    return records
