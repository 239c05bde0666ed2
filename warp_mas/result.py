"""What a propagation returns: the shading (step 3 of the paper) and the blackboard behind it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scene import PointLight


@dataclass
class Result:
    """Shading of a scene, as NumPy arrays on the host.

    Attributes
    ----------
    shading : ndarray of float32, shape ``grid + (3,)``
        Linear HDR RGB per cell: the lights' hard shadings combined by ``combine``.
    per_light : ndarray of float32, shape ``(n_lights,) + grid + (3,)``, or None
        Each light's own hard shading (None after ``propagate(..., per_light=False)``).
    blackboard : Blackboard or None
        The per-light, per-cell ray data the propagation wrote (None after
        ``per_light=False``; a ``Propagator``'s results share its live blackboard).
    method, combine : str
        How it was computed.
    lights : list of PointLight
    voxel_size : float
    origin : tuple of float
    name : str
    samples : int
        Sub-cell samples per cell (``method="exact"``); 1 for Bresenham.
    stats : dict
        ``seconds``, ``work`` (cells visited by all rays), ``full`` and the like.

    On the CPU ``shading`` and ``per_light`` are views of the Warp arrays the shading kernel
    wrote, which stay available as ``device_shading`` and ``device_per_light``. With a single
    light (and so the same values), ``per_light[0]`` and ``shading`` share one buffer: copy
    before changing one in place.
    """

    shading: np.ndarray
    per_light: np.ndarray
    blackboard: object
    method: str
    combine: str
    lights: list[PointLight]
    voxel_size: float = 1.0
    origin: tuple[float, ...] = ()
    name: str = "scene"
    samples: int = 1
    stats: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.shading.shape[:-1])

    @property
    def ndim(self) -> int:
        return self.shading.ndim - 1

    def __repr__(self) -> str:
        from .describe import arrays_nbytes, nbytes_text, plural, range_text, shape_text

        held = arrays_nbytes(self.shading, self.per_light)
        blackboard = getattr(self.blackboard, "nbytes", 0) or 0
        samples = f", samples={self.samples}" if self.method == "exact" else ""
        seconds = self.stats.get("seconds")
        timing = f", {seconds:.3g} s" if isinstance(seconds, (int, float)) else ""
        return (f"Result({self.name!r}, {shape_text(self.shape)} grid, method={self.method!r}, "
                f"combine={self.combine!r}{samples}, {plural(len(self.lights), 'light')}, "
                f"shading {range_text(self.shading)}, {nbytes_text(held)} arrays"
                + (f" + {nbytes_text(blackboard)} blackboard" if blackboard else "") + f"{timing})")

    def _repr_png_(self) -> bytes:
        """The picture a notebook shows: ``warp_mas.display.preview`` of the shading."""
        from .display import preview
        from .io.preview import png_bytes

        return png_bytes(preview(self.shading))
