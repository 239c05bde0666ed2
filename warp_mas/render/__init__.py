"""Camera views of 3D scenes: ``Camera`` and ``render_view`` (linear HDR images).

``render_view(scene, result, camera)`` ray-marches the absorption grid from a pinhole camera
and lights what it crosses with the propagated shading in ``result``: opaque cells are diffuse
surfaces, semi-opaque cells an absorbing, lit medium (see ``warp_mas.render.view``).
"""

from .camera import Camera
from .image import ViewImage
from .view import ViewRenderer, render_view

__all__ = ["Camera", "ViewImage", "ViewRenderer", "render_view"]
