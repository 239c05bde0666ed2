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
    bounces : int
        Orders of diffuse reflection included (``propagate(..., bounces=N)``); 0: direct light.
    surface_irradiance : ndarray of float32, shape ``(2 * ndim,) + grid + (3,)``
        Irradiance on each face of each opaque cell, faces in axis order, minus side then plus
        side (``(-z, +z, -y, +y, -x, +x)`` in 3D), direct plus ``bounces`` orders of reflection;
        0 where the face is not a surface. Computed on first access when ``bounces == 0``
        (method ``"exact"``, physical falloff only; see ``warp_mas.interreflection``).
    direct_shading, indirect_shading : ndarray of float32, shape ``grid + (3,)``
        The direct and the reflected part of ``shading`` (``indirect_shading`` is 0 for
        ``bounces == 0``).
    surface_irradiance_direct : ndarray, like ``surface_irradiance``
        Its direct part.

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
    bounces: int = 0
    _surface_irradiance: np.ndarray | None = field(default=None, repr=False)
    _surface_irradiance_direct: np.ndarray | None = field(default=None, repr=False)
    _direct_shading: np.ndarray | None = field(default=None, repr=False)
    _indirect_shading: np.ndarray | None = field(default=None, repr=False)
    #: ``(scene, device, weights)`` to compute the direct surface irradiance from on demand
    _surface_source: tuple | None = field(default=None, repr=False)

    @property
    def surface_irradiance(self) -> np.ndarray:
        if self._surface_irradiance is None:
            if self._surface_source is None:
                raise ValueError("surface_irradiance needs a result of propagate(..., method='exact'); this one "
                                 f"has method={self.method!r}")
            from .interreflection import surface_irradiance

            self._surface_irradiance = surface_irradiance(*self._surface_source)
        return self._surface_irradiance

    @surface_irradiance.setter
    def surface_irradiance(self, value):
        self._surface_irradiance = value

    @property
    def surface_irradiance_direct(self) -> np.ndarray:
        if self._surface_irradiance_direct is None:
            return self.surface_irradiance if self.bounces == 0 else None
        return self._surface_irradiance_direct

    @surface_irradiance_direct.setter
    def surface_irradiance_direct(self, value):
        self._surface_irradiance_direct = value

    @property
    def direct_shading(self) -> np.ndarray:
        return self.shading if self._direct_shading is None else self._direct_shading

    @direct_shading.setter
    def direct_shading(self, value):
        self._direct_shading = value

    @property
    def indirect_shading(self) -> np.ndarray:
        return np.zeros_like(self.shading) if self._indirect_shading is None else self._indirect_shading

    @indirect_shading.setter
    def indirect_shading(self, value):
        self._indirect_shading = value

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
