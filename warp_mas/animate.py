"""Render a keyframed animation frame by frame with the incremental propagator.

:func:`animate` steps a scene's ``[[animation]]`` tracks (``warp_mas.animation``) through its
frames. The lights stay where they are, so one :class:`~warp_mas.incremental.Propagator` carries
the blackboard from frame to frame and recomputes only what each move can affect (see
``warp_mas.incremental``). It writes

* ``OUTDIR/<stem>_0000.exr``, ``<stem>_0001.exr``, ... -- each frame's shading
  (``warp_mas.io.exr.write_exr``: 2D single part, 3D one part per z-slice);
* ``OUTDIR/<stem>.gif`` -- a tone-mapped preview (2D: the whole grid; 3D: the camera view, or
  the middle slice across ``slice_axis`` with ``view="slice"``), enlarged to at least 512 pixels; or one
  ``<stem>_0000.png``... per frame with ``preview="png"``;

and returns one record per frame: the work done and the time taken. Every output is reserved
before the first frame (``warp_mas.io.outputs``), written to a temporary file and renamed into
place only after the last frame: if anything fails or is interrupted, only those temporary
files (and the folders it created) are removed, and files from earlier runs stay as they were.
An output that is one of the run's inputs (the scene file, a mask or voxel file) is refused.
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


def _preview_image(scene, shading: np.ndarray, slice_axis: int, look: dict, view=None, absorption=None,
                   objects: bool = True) -> np.ndarray:
    """A frame's picture: the 2D shading with the frame's objects and the lights, a 3D camera
    view (``view``: an HDR image, already exposed) or a 3D slice (``+z`` up, objects drawn, a
    scale bar); at least PREVIEW_SIZE pixels."""
    from .display import enlarge_factor, slice_view, upscale_nearest
    from .previews import shading_picture, view_picture

    if view is not None:
        picture = view_picture(view, curve=look["curve"], gamma=look["gamma"])
    elif shading.ndim == 3:
        return shading_picture(scene, shading, absorption=absorption, objects=objects, min_size=PREVIEW_SIZE, **look)
    else:  # a slice, +z up, with the frame's objects; true to scale, so it gets a scale bar
        from .annotate import scale_bar
        from .display import picture as draw

        flip = slice(None, None, -1) if slice_axis in (1, 2) else slice(None)
        cut = slice_view(shading, axis=slice_axis)[flip]
        cells = slice_view(absorption, axis=slice_axis)[flip] if objects and absorption is not None else None
        picture = draw(cut, look["exposure"], None, cells, curve=look["curve"], gamma=look["gamma"],
                       min_size=PREVIEW_SIZE)
        return scale_bar(picture, float(enlarge_factor(cut.shape, PREVIEW_SIZE)), "cells")
    factor = enlarge_factor(picture.shape, PREVIEW_SIZE)
    return upscale_nearest(picture, factor) if factor > 1 else picture


def _preview_shape(scene, camera, slice_axis: int) -> tuple[int, int]:
    """Height and width of a preview picture, as :func:`_preview_image` makes it."""
    if camera is not None:
        h, w = camera.size
    elif scene.ndim == 2:
        h, w = scene.shape
    else:
        h, w = (n for axis, n in enumerate(scene.shape) if axis != slice_axis)
    factor = max(1, PREVIEW_SIZE // max(h, w))
    return h * factor, w * factor


def _check_gif_memory(scene, n_frames: int, camera, slice_axis: int) -> None:
    """The GIF keeps every frame's picture until the end: refuse what cannot fit, up front."""
    from .memory import require

    h, w = _preview_shape(scene, camera, slice_axis)
    # the uint8 RGB pictures, plus Pillow's RGB and palette copies while it encodes
    require(n_frames * h * w * 3 * 3, f"a GIF preview of {n_frames} frames of {w}x{h} pixels",
            "pass preview='png' (one file per frame, nothing kept) or render fewer frames")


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


def frame_step(prop, scene, frame: int, *, camera=None, preview=None, slice_axis: int = 0, look: dict | None = None,
               objects: bool = True, device=None):
    """Move the animated objects of ``prop`` (a :class:`~warp_mas.incremental.Propagator` of
    ``scene``) to their offsets at ``frame`` and propagate.

    ``look`` holds the preview's ``exposure`` (stops, or ``"auto"``), ``curve`` and ``gamma``;
    an ``"auto"`` exposure is measured on this frame (:mod:`warp_mas.previews`). Returns the
    result, the preview image (uint8; None without ``preview``) and the look with its exposure
    in stops, to pass to the later frames so that every frame shares it.
    """
    from . import animation

    offsets = animation.object_offsets(scene, frame) if scene.objects else []
    for index, offset in enumerate(offsets):
        prop.move_object(index, offset)
    result = prop.run()
    if preview is None:
        return result, None, look
    from .display import slice_view
    from .previews import camera_view, shading_exposure

    look = dict(look or {"exposure": "auto", "curve": "clamp", "gamma": 2.2})
    frame_view = None
    if look["exposure"] == "auto" and (scene.ndim == 2 or camera is None):
        look["exposure"] = shading_exposure(
            scene, result.shading if scene.ndim == 2 else slice_view(result.shading, axis=slice_axis), "auto",
            gamma=look["gamma"],
            absorption=prop.absorption if scene.ndim == 2 else slice_view(prop.absorption, axis=slice_axis))
    if camera is not None:
        moved = [obj.translated(offset) for obj, offset in zip(scene.objects, offsets)]
        frame_view, stops, _ = camera_view(scene.replace(absorption=prop.absorption, objects=moved), result,
                                           exposure=look["exposure"], device=device, camera=camera)
        look["exposure"] = stops
    image = _preview_image(scene, result.shading, slice_axis, look, frame_view, absorption=prop.absorption,
                           objects=objects)
    return result, image, look


def frame_record(frame: int, stats: dict, full_work, start: float, exr_path) -> dict:
    """The record :func:`animate` returns for one frame (``start``: ``time.perf_counter()``
    when the frame began)."""
    return {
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


def reserve_outputs(outputs, stem: str, frames: list[int], *, write_exr: bool, preview) -> dict:
    """Reserve every file of a run in ``outputs`` (a :class:`~warp_mas.io.outputs.Outputs`)
    before its first frame: ``{"exr": {frame: temp}, "png": {frame: temp}, "gif": temp or None}``.
    An output that is one of the run's inputs, or a folder that cannot be written, is refused
    here, before any work."""
    outputs.make_folder()
    return {"exr": {f: outputs.path(f"{stem}_{f:04d}.exr") for f in frames} if write_exr else {},
            "png": {f: outputs.path(f"{stem}_{f:04d}.png") for f in frames} if preview == "png" else {},
            "gif": outputs.path(f"{stem}.gif") if preview == "gif" else None}


def write_frame(outputs, temps: dict, frame: int, result, image):
    """Write a frame's reserved EXR and PNG (``temps`` from :func:`reserve_outputs`) to their
    temporary files. Returns the EXR's final path (where it lands when the run commits) or None."""
    exr_path = None
    if frame in temps["exr"]:
        from .io.exr import write_exr as _write_exr

        _write_exr(temps["exr"][frame], result)
        exr_path = outputs.final(temps["exr"][frame])
    if frame in temps["png"]:
        from .io.preview import write_png

        write_png(temps["png"][frame], image)
    return exr_path


def preview_camera(scene, preview, view):
    """The camera of a 3D scene's previews (``view="camera"``), else None."""
    if scene.ndim == 3 and view == "camera" and preview is not None:
        from .render import Camera

        return Camera.from_scene(scene)
    return None


def animate(scene, outdir, *, method: str | None = None, combine: str | None = None, samples: int | None = None,
            device=None, frames=None, write_exr: bool = True, preview: str | None = "gif", progress=None,
            memory_cap_bytes=None, exposure="auto", fps: float = 12.0, slice_axis: int = 0,
            view: str = "camera", curve: str = "clamp", gamma=2.2, objects: bool = True,
            client=None, inputs=(), threads: int | None = None) -> list[dict]:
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
    exposure : float or "auto", optional
        Preview exposure in stops, the same for every frame; ``"auto"`` measures it on the
        first frame (``warp_mas.previews``).
    curve, gamma : optional
        Preview tone curve and display gamma (``warp_mas.display.tonemap``).
    objects : bool, optional
        2D previews: draw each frame's objects (and mark the lights).
    fps : float, optional
        GIF frame rate.
    slice_axis : int, optional
        For 3D scenes previewed with ``view="slice"``: the axis whose middle slice is shown.
    view : {"camera", "slice"}, optional
        What a 3D preview shows: the scene through its ``[camera]`` (or the default framing,
        ``warp_mas.render``), or the middle slice of the shading volume.
    client : dask.distributed.Client, optional
        Spread the frames over a Dask cluster in contiguous chunks, each one incremental from
        a full propagation of its first frame (``warp_mas.distributed.animate_on``, which has
        the finer controls). The frames are those of a local run; this process writes every
        file, as it does locally. ``device`` is then the device every worker uses (default:
        each worker's own).
    inputs : iterable of path, optional
        More files the run reads (the scene file when ``scene`` is a Scene); no output may be
        one of them. The scene file (``scene`` given as a path) and the files of mask and voxel
        objects are always included.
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
    from .incremental import Propagator

    if client is not None:
        from .distributed import animate_on

        return animate_on(client, scene, outdir, method=method, combine=combine, samples=samples, device=device,
                          frames=frames, write_exr=write_exr, preview=preview, progress=progress,
                          memory_cap_bytes=memory_cap_bytes, exposure=exposure, fps=fps, slice_axis=slice_axis,
                          view=view, curve=curve, gamma=gamma, objects=objects, inputs=inputs)
    scene, source, outdir, preview, progress, chosen = check_arguments(
        scene, outdir, frames=frames, write_exr=write_exr, preview=preview, progress=progress, view=view,
        slice_axis=slice_axis, fps=fps, exposure=exposure, curve=curve, gamma=gamma)
    stem = _stem(scene, source)
    prop = Propagator(scene, method, combine, samples=samples, device=device, memory_cap_bytes=memory_cap_bytes,
                      threads=threads)
    if preview == "gif":
        from .io.preview import write_gif  # checked now, not after the last frame
    if write_exr:
        from .io.exr import write_exr as _write_exr  # noqa: F401 (checked now)
    if preview == "png":
        from .io.preview import write_png  # noqa: F401

    camera = preview_camera(scene, preview, view)
    if preview == "gif":
        _check_gif_memory(scene, len(chosen), camera, slice_axis)
    from .io.outputs import Outputs, input_paths

    outputs = Outputs(outdir, inputs=input_paths(scene, source) + _paths(inputs))
    look = {"exposure": exposure, "curve": curve, "gamma": gamma}  # the first frame fixes an "auto" exposure
    records: list[dict] = []
    images = []
    full_work = None
    with outputs:  # every file renamed into place after the last frame; none on a failure
        temps = reserve_outputs(outputs, stem, chosen, write_exr=write_exr, preview=preview)
        for frame in chosen:
            start = time.perf_counter()
            result, image, look = frame_step(prop, scene, frame, camera=camera, preview=preview,
                                             slice_axis=slice_axis, look=look, objects=objects, device=device)
            if result.stats["full"]:
                full_work = result.stats["work"]
            exr_path = write_frame(outputs, temps, frame, result, image)
            if preview == "gif":
                images.append(image)
            record = frame_record(frame, result.stats, full_work, start, exr_path)
            records.append(record)
            if progress is not None:
                progress(format_frame(record))
            del result
        if temps["gif"] is not None:
            write_gif(temps["gif"], images, fps=fps)
    return records


def _paths(inputs) -> list[Path]:
    if isinstance(inputs, (str, bytes, os.PathLike)):
        inputs = [inputs]
    return [Path(p) for p in inputs]


def check_arguments(scene, outdir, *, frames, write_exr, preview, progress, view, slice_axis, fps=12.0,
                    exposure="auto", curve="clamp", gamma=2.2):
    """Validate :func:`animate`'s arguments (loading ``scene`` if it is a path). Returns
    ``(scene, source path or None, outdir as Path, preview, progress callable or None, frames)``."""
    from . import animation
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
    from .io.outputs import check_folder

    outdir = check_folder(outdir, "outdir")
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
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not (0 < fps <= 100):
        raise ValueError(f"fps must be a number in (0, 100], got {fps!r}")
    if preview is not None:  # a bad exposure, curve or gamma fails now, not after frame 0
        from .display import tonemap

        tonemap(np.zeros((1, 1, 3), np.float32), exposure=0.0 if exposure == "auto" else exposure, curve=curve,
                gamma=gamma)
    chosen = _frame_list(frames, animation.frame_count(scene))
    return scene, source, outdir, preview, progress, chosen
