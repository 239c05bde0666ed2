"""The pictures the command line writes for a scene: one function per kind of preview.

* :func:`shading_picture` -- a 2D shading with its objects drawn and its lights marked, at
  least :data:`~warp_mas.display.PREVIEW_MIN_SIZE` pixels on its longer side;
* :func:`camera_view` -- a 3D scene through its camera, exposed automatically, and
  :func:`view_picture`, its display picture;
* :func:`difference_picture` -- a signed difference of two 2D shadings, with a colour bar.

Tone mapping defaults to linear with a clamp after an automatic exposure
(:func:`warp_mas.display.auto_exposure`): the lit level shows as a light white, penumbra
grey, umbra black, tinted light in its colour.
"""

from __future__ import annotations

import numpy as np

from .display import (PREVIEW_CURVE, PREVIEW_GAMMA, PREVIEW_MIN_SIZE, auto_exposure, picture, resolve_exposure, to_uint8,
                      tonemap)

__all__ = ["shading_picture", "shading_exposure", "camera_view", "view_picture", "difference_picture"]


#: The percentile of the view's brightest channel that an image-metered exposure (lights with a
#: falloff) shows at paper white.
IMAGE_METER_PERCENTILE = 90.0


def _free_cells(absorption: np.ndarray) -> np.ndarray:
    return np.asarray(absorption).max(axis=-1) <= 0


def shading_exposure(scene, shading, exposure="auto", *, gamma=PREVIEW_GAMMA, absorption=None) -> float:
    """Stops for a 2D preview: ``exposure`` itself, or for ``"auto"`` the exposure that shows the
    lit level of the empty cells at :data:`~warp_mas.display.PAPER_WHITE`."""
    absorption = scene.absorption if absorption is None else absorption
    return resolve_exposure(shading, exposure, gamma=gamma, mask=_free_cells(absorption))


def shading_picture(scene, shading, *, exposure="auto", curve: str = PREVIEW_CURVE, gamma=PREVIEW_GAMMA,
                    objects: bool = True, lights: bool = True, absorption=None,
                    min_size: int = PREVIEW_MIN_SIZE) -> np.ndarray:
    """A 2D shading as a ``uint8`` picture: objects in their colours, outlined; lights marked.

    Parameters
    ----------
    scene : Scene
        A 2D scene: its absorption (or ``absorption``, for a frame of an animation), albedo
        (if it has one) and lights.
    shading : ndarray, shape ``(ny, nx, 3)``
        Linear shading of the scene.
    exposure : float or "auto"
        Stops, or automatic (:func:`shading_exposure`).
    curve, gamma : optional
        As for :func:`warp_mas.display.tonemap`.
    objects, lights : bool
        Draw the objects (:func:`warp_mas.display.picture`), mark the lights.
    min_size : int
        The longer side is enlarged (nearest neighbour, whole factor) to at least this.
    """
    from .palette import scene_albedo

    absorption = scene.absorption if absorption is None else np.asarray(absorption)
    stops = shading_exposure(scene, shading, exposure, gamma=gamma, absorption=absorption)
    albedo = scene_albedo(scene)
    colors = None
    if albedo is not None:
        from .palette import material_tint

        colors = np.where((absorption.min(axis=-1) >= 1.0)[..., None], albedo, material_tint(absorption))
    return picture(shading, stops, None, absorption if objects else None,
                   lights=scene.light_positions if lights else None,
                   light_colors=scene.light_colors if lights else None, colors=colors,
                   curve=curve, gamma=gamma, min_size=min_size)


def camera_view(scene, result, *, exposure="auto", samples: int | None = None, colors="material", device=None,
                camera=None, threads: int | None = None):
    """Render a 3D scene through its camera with an automatic exposure.

    The exposure (``"auto"``) shows the lit level of the cells that are not opaque (their
    shading's high percentile, :func:`warp_mas.display.auto_exposure`) at
    :data:`~warp_mas.display.PAPER_WHITE`: a white surface facing the light is a light white.
    With a falloff (physical units) the image itself is metered instead: the high percentile of
    an unexposed one-ray-per-pixel view over black, at :data:`IMAGE_METER_PERCENTILE` (a
    photographer's exposure for the room, letting a hot spot next to a light clip).
    It scales the scene's radiance, not the sky behind it.

    Returns
    -------
    image : ndarray of float32, shape ``(h, w, 3)``
        Linear HDR view (the scene's radiance times ``2 ** stops``, over the background).
    stops : float
        The exposure used.
    camera : warp_mas.render.Camera
        The camera used (``camera``, or ``Camera.from_scene(scene)``).
    """
    from .render import Camera, render_view
    from .render.view import DEFAULT_SAMPLES

    camera = Camera.from_scene(scene) if camera is None else camera
    shading = result.shading if hasattr(result, "shading") else np.asarray(result)
    if exposure == "auto" and any(light.falloff != "none" for light in scene.lights):
        # With falloff the cells next to a light outshine the room by orders of magnitude, so the
        # shading's percentile says little about what the camera sees: expose the image itself
        # (one ray per pixel, unexposed, over black), as a camera's meter would.
        probe = render_view(scene, result, camera, exposure=1.0, samples=1, colors=colors, device=device,
                            background=(0.0, 0.0, 0.0), threads=threads)
        stops = auto_exposure(np.asarray(probe), percentile=IMAGE_METER_PERCENTILE)
    else:
        stops = resolve_exposure(shading, exposure, mask=np.asarray(scene.absorption).min(axis=-1) < 1.0)
    image = render_view(scene, result, camera, exposure=float(2.0 ** stops),
                        samples=DEFAULT_SAMPLES if samples is None else samples, colors=colors, device=device,
                        threads=threads)
    return image, stops, camera


def view_picture(image, *, curve: str = PREVIEW_CURVE, gamma=PREVIEW_GAMMA) -> np.ndarray:
    """A rendered (already exposed) view as a ``uint8`` picture."""
    return to_uint8(tonemap(image, exposure=0.0, curve=curve, gamma=gamma))


def difference_picture(a, b, *, scale_to: int = PREVIEW_MIN_SIZE) -> np.ndarray:
    """``a - b`` of two 2D shadings (their mean over RGB) in a blue-white-red map, enlarged to
    at least ``scale_to`` pixels, with a colour bar from ``-m`` to ``m``, ``m`` the largest
    absolute difference."""
    from .annotate import color_bar, colormap
    from .display import enlarge_factor, upscale_nearest

    diff = np.asarray(a, np.float64).mean(axis=-1) - np.asarray(b, np.float64).mean(axis=-1)
    diff = np.nan_to_num(diff)
    m = float(np.abs(diff).max())
    m = m if m > 0 else 1.0
    img = colormap(diff / m, "diverging")
    img = upscale_nearest(img, enlarge_factor(img.shape, scale_to))
    return color_bar(img, -m, m, name="diverging")
