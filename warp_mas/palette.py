"""Display colours of materials: what an object looks like in previews and camera views.

The absorption model gives a semi-opaque material a colour of its own: the light it lets
through. An opaque material (``a = 1`` in every channel) has none, so opaque objects get a
colour from a fixed palette: one colour per object of a scene file, so that a chair, a wall
and the floor can be told apart, or one neutral colour for a grid with no object list. A
scene's ``albedo`` (diffuse reflectance, where it is given and not zero) wins over both.

Everything here is plain NumPy and returns linear RGB in ``[0, 1]``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["OPAQUE_2D", "OPAQUE_NEUTRAL", "OPAQUE_PALETTE", "TINT_TRANSMITTANCE", "material_tint", "object_ids",
           "scene_albedo", "surface_colors"]

#: Colour of opaque objects in 2D previews: the green of the paper's figures.
OPAQUE_2D = (0.20, 0.50, 0.26)

#: Colour of opaque cells in 3D when the scene has no object list (a light grey).
OPAQUE_NEUTRAL = (0.80, 0.80, 0.80)

#: Colours of the opaque objects of a 3D scene file, by object index (cycled): muted hues of
#: similar lightness, so that neighbouring objects differ and none dominates the picture.
OPAQUE_PALETTE = (
    (0.86, 0.82, 0.74),  # cream (the first object of a scene is often its floor)
    (0.52, 0.62, 0.78),  # slate blue
    (0.78, 0.60, 0.42),  # sand
    (0.48, 0.68, 0.50),  # sage
    (0.84, 0.50, 0.40),  # terracotta
    (0.66, 0.56, 0.80),  # lavender
    (0.86, 0.74, 0.40),  # mustard
    (0.46, 0.72, 0.72),  # teal
)

#: A semi-opaque material is shown in the colour it transmits through the thickness at which
#: its most absorbed channel keeps this fraction: deep enough to show the hue of a faint glass,
#: light enough that a strong filter does not turn black.
TINT_TRANSMITTANCE = 0.45


def material_tint(absorption) -> np.ndarray:
    """The colour a semi-opaque material transmits, per cell (or per material).

    Parameters
    ----------
    absorption : array_like, shape ``(..., 3)``
        Absorption per cell length, in ``[0, 1]``.

    Returns
    -------
    ndarray of float64, shape ``(..., 3)``
        ``(1 - a) ** k`` with ``k`` the thickness (in cells) at which the most absorbed channel
        transmits :data:`TINT_TRANSMITTANCE`: a grey material gives that grey, a tinted one its
        hue with the weakest channel at :data:`TINT_TRANSMITTANCE`. Empty cells give white and
        opaque cells black.
    """
    a = np.clip(np.asarray(absorption, np.float64), 0.0, 1.0)
    if a.shape[-1:] != (3,):
        raise ValueError(f"absorption must have shape (..., 3), got {a.shape}")
    top = a.max(axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where((top > 0) & (top < 1), np.log(TINT_TRANSMITTANCE) / np.log1p(-np.minimum(top, 1 - 1e-12)), 0.0)
        tint = np.where(a >= 1.0, 0.0, np.exp(k * np.log1p(-np.minimum(a, 1 - 1e-12))))
    return np.clip(tint, 0.0, 1.0)


def object_ids(objects, shape) -> np.ndarray:
    """Which object of a list painted each cell last (``-1``: none), as the rasteriser paints
    them in order, later ones on top. An object of the ``empty`` material erases."""
    ids = np.full(tuple(shape), -1, dtype=np.int64)
    for index, obj in enumerate(objects):
        try:
            mask = obj.mask(shape)
        except (ValueError, TypeError, AttributeError):
            continue  # an object that does not fit this grid (another dimension) paints nothing
        empty = np.max(np.asarray(getattr(obj, "material", (1.0, 1.0, 1.0)), np.float64)) <= 0.0
        ids[mask] = -1 if empty else index
    return ids


def scene_albedo(scene) -> np.ndarray | None:
    """The scene's ``albedo`` (grid-shaped RGB) where it has one that is not all zero, else ``None``."""
    albedo = getattr(scene, "albedo", None)
    if albedo is None:
        return None
    albedo = np.asarray(albedo, np.float64)
    if albedo.shape != tuple(scene.shape) + (3,) or not np.any(albedo > 0):
        return None
    return np.clip(albedo, 0.0, 1.0)


def surface_colors(scene, objects=None, *, opaque=None) -> np.ndarray:
    """A display colour for every cell of a scene: what its objects look like.

    Parameters
    ----------
    scene : Scene
        Its ``absorption`` says where objects are; its ``objects`` (a scene file's shapes)
        which object each opaque cell belongs to; its ``albedo``, if any, their colour.
    objects : list, optional
        Shapes to use instead of ``scene.objects`` (for instance moved by an animation).
    opaque : sequence of 3 float, optional
        One colour for every opaque cell (instead of a palette colour per object).

    Returns
    -------
    ndarray of float32, shape ``scene.shape + (3,)``
        Where the scene has a non-zero albedo: the albedo. Elsewhere: opaque cells the
        ``opaque`` colour, or their object's :data:`OPAQUE_PALETTE` colour, or
        :data:`OPAQUE_NEUTRAL`; semi-opaque cells their :func:`material_tint`; empty cells white.
    """
    a = np.asarray(scene.absorption, np.float64)
    albedo = scene_albedo(scene)
    if albedo is not None:
        return albedo.astype(np.float32)
    colors = material_tint(a)
    solid = a.min(axis=-1) >= 1.0
    if opaque is not None:
        colors[solid] = np.asarray(opaque, np.float64)
    else:
        colors[solid] = OPAQUE_NEUTRAL
        objects = scene.objects if objects is None else objects
        if objects:
            ids = object_ids(objects, scene.shape)
            palette = np.asarray(OPAQUE_PALETTE, np.float64)
            owned = solid & (ids >= 0)
            colors[owned] = palette[ids[owned] % len(palette)]
    return colors.astype(np.float32)
