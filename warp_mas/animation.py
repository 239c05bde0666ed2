"""Keyframed object motion: the frames of an animated scene.

A scene's ``animation`` is a list of tracks, one per moving object::

    {"object": 2, "keyframes": [{"frame": 0, "offset": (0.0, 0.0)},
                                {"frame": 30, "offset": (0.0, 40.0)}]}

``offset`` is the translation of ``scene.objects[object]`` at that frame, in grid coordinates
(array-axis order). Between keyframes the offset is interpolated linearly; before the first
and after the last keyframe it is held constant. Objects without a track stay where they are.
The frame count is ``scene.render["frames"]`` when set (scene files always set it), else the
last keyframe + 1.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .objects import rasterize
from .scene import Scene

__all__ = ["frame_count", "interpolate_offset", "object_offsets", "objects_at_frame", "scene_at_frame",
           "scene_background"]


def _tracks(scene: Scene) -> list[dict]:
    tracks = list(scene.animation or [])
    n = len(scene.objects)
    seen = set()
    for i, track in enumerate(tracks):
        if not isinstance(track, dict) or "object" not in track or "keyframes" not in track:
            raise ValueError(f"animation[{i}] must be a dict with 'object' and 'keyframes', got {track!r}")
        obj = track["object"]
        if isinstance(obj, bool) or not isinstance(obj, (int, np.integer)) or not (0 <= obj < n):
            raise ValueError(f"animation[{i}].object must be an index into the scene's {n} objects, got {obj!r}")
        if int(obj) in seen:
            raise ValueError(f"animation[{i}].object = {obj}: that object already has a track")
        seen.add(int(obj))
        if not track["keyframes"]:
            raise ValueError(f"animation[{i}].keyframes must hold at least one keyframe, got []")
    return tracks


def frame_count(scene: Scene) -> int:
    """Number of frames of ``scene``: ``render["frames"]``, else last keyframe + 1 (1 if static)."""
    frames = (scene.render or {}).get("frames")
    if frames is not None:
        if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
            raise ValueError(f"scene.render['frames'] must be an int >= 1, got {frames!r}")
        return int(frames)
    last = [int(kf["frame"]) for track in _tracks(scene) for kf in track["keyframes"]]
    return max(last, default=0) + 1


def interpolate_offset(keyframes: Sequence[dict], frame: float, ndim: int) -> tuple[float, ...]:
    """Offset at ``frame`` from keyframes ``[{"frame": int, "offset": seq}, ...]``.

    Linear between neighbouring keyframes, constant before the first and after the last.
    ``frame`` may be fractional (for motion blur or smooth previews).
    """
    frames = sorted(keyframes, key=lambda kf: kf["frame"])
    if not frames:
        return (0.0,) * ndim
    times = np.array([float(kf["frame"]) for kf in frames])
    offsets = np.array([np.asarray(kf["offset"], dtype=np.float64) for kf in frames])
    if offsets.shape != (len(frames), ndim):
        raise ValueError(f"keyframe offsets must have {ndim} components, got {[kf['offset'] for kf in frames]!r}")
    return tuple(float(np.interp(frame, times, offsets[:, axis])) for axis in range(ndim))


def _check_frame(scene: Scene, frame) -> float:
    if isinstance(frame, bool) or not isinstance(frame, (int, float, np.integer, np.floating)):
        raise TypeError(f"frame must be a number, got {frame!r}")
    n = frame_count(scene)
    if not (math.isfinite(frame) and 0 <= frame <= n - 1):
        raise ValueError(f"frame must be in [0, {n - 1}] (the scene has {n} frames), got {frame!r}")
    return float(frame)


def object_offsets(scene: Scene, frame) -> list[tuple[float, ...]]:
    """The translation of every object of ``scene`` at ``frame``, one tuple per object.

    Parameters
    ----------
    scene : Scene
    frame : int or float
        In ``[0, frame_count(scene) - 1]``.

    Returns
    -------
    list of tuple of float
        ``len(scene.objects)`` offsets; zeros for objects without a track.
    """
    frame = _check_frame(scene, frame)
    offsets = [(0.0,) * scene.ndim for _ in scene.objects]
    for track in _tracks(scene):
        offsets[int(track["object"])] = interpolate_offset(track["keyframes"], frame, scene.ndim)
    return offsets


def objects_at_frame(scene: Scene, frame) -> list:
    """Copies of ``scene.objects`` moved to ``frame`` (the scene's own objects are untouched)."""
    return [obj.translated(off) if any(off) else obj
            for obj, off in zip(scene.objects, object_offsets(scene, frame))]


def scene_background(scene: Scene) -> tuple[float, float, float]:
    """The background absorption the scene's objects were painted over.

    ``scene.render["background"]`` when present (scene files set it); otherwise the value of
    any cell no object covers, or empty when the objects cover every cell.
    """
    background = (scene.render or {}).get("background")
    if background is not None:
        return tuple(float(v) for v in background)  # type: ignore[return-value]
    covered = np.zeros(scene.shape, dtype=bool)
    for obj in scene.objects:
        covered |= obj.mask(scene.shape)
    free = np.argwhere(~covered)
    if len(free) == 0:
        return (0.0, 0.0, 0.0)
    return tuple(float(v) for v in scene.absorption[tuple(free[0])])  # type: ignore[return-value]


def scene_at_frame(scene: Scene, frame) -> Scene:
    """The scene as it is at ``frame``: objects moved and the grid re-rasterised.

    Parameters
    ----------
    scene : Scene
        The base (frame-independent) scene, e.g. from :func:`~warp_mas.load_scene`.
    frame : int or float
        In ``[0, frame_count(scene) - 1]``.

    Returns
    -------
    Scene
        A snapshot: ``objects`` are the moved copies and ``absorption`` their rasterisation;
        lights, render settings, animation and camera are shared with ``scene``, whose own
        ``objects`` and ``absorption`` stay unmoved. Always derive frames from the base scene,
        not from a snapshot (the offsets are relative to the base positions).
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene, got {type(scene).__name__}")
    if not scene.objects:  # a scene built from an array: nothing to move
        _check_frame(scene, frame)
        return scene.replace()
    moved = objects_at_frame(scene, frame)
    absorption = rasterize(moved, scene.shape, scene_background(scene))
    return scene.replace(absorption=absorption, objects=moved)
