"""The paper's agents in plain Python: light agents, object agents and the control agent.

Map to the paper
----------------
* **Step 1, scene initialisation** (section 3): :class:`ControlAgent` creates one object agent
  per cell from the cell's absorption colour and logs it into the blackboard's control policy
  (section 3.4, Figure 10), and one :class:`LightAgent` per point light.
* **Object agents** (sections 3 and 3.1, Figure 6): :class:`EmptyAgent` leaves light unchanged,
  :class:`SemiOpaqueAgent` absorbs part of it, :class:`OpaqueAgent` absorbs all of it
  (section 3.5). They are Dong's knowledge sources (section 3.4): a *condition* (the ray is in
  my zone) and an *action* (modulate the ray by my absorption, write it back to my zone, and
  pass it on to the next cell of its Bresenham line). They are reactive (perception-action
  cycle, Figure 6): perception is the blackboard's notification (implicit invocation,
  section 3.3); they never poll.
* **Step 2, light propagation** (sections 3.1 and 3.4, Figure 11): each :class:`LightAgent`
  computes the initial ray data toward the centre of every boundary cell and writes it to the
  blackboard zone of its own cell; the blackboard then invokes the object agents, and the
  propagation "continues from one object agent to another until the light ray data leaves the
  scene or until the intensity drops to zero".
* **Step 3, shading computation** (section 3.4): "once there is not active light rays in the
  system, the control agent takes the final version of the BB and creates an image for each
  light source" (the hard shadings, :attr:`ReferenceResult.per_light`); "to compute the soft
  shading ... an average color from all hard shading images" (``combine="mean"``).

This is the oracle the Warp kernels are tested against (``warp_mas.kernels.bresenham``): small
grids only, clarity over speed. Its exact semantics:

* transmittance starts at ``(1, 1, 1)`` in float32; at every visited cell ``c``, from the
  light's cell to the boundary cell, ``t = t * (float32(1) - a_c)`` per channel in float32, and
  the modulated ``t`` is recorded in zone ``c``;
* the ray then ends if every channel of ``t`` is exactly 0, or if ``c`` is its destination;
  otherwise it takes one Bresenham step (``RayData.advanced``);
* ``hard[L, c] = intensity_L * color_L * falloff_L(r) * transmittance_sum / count`` where
  ``count > 0``, else 0, with ``r`` the distance from the light to the cell centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import boundary_cells, cell_centres, light_cell, lifted_point
from ..scene import FALLOFFS, PointLight, Scene
from .blackboard import Blackboard, Cell, RayData

METHODS = ("bresenham",)
COMBINES = ("mean", "sum")


# -- light agents -----------------------------------------------------------------------------


@dataclass(frozen=True)
class LightAgent:
    """A point light agent: it starts the propagation by emitting ray data.

    Parameters
    ----------
    position : tuple of float
        ``(y, x)`` or ``(z, y, x)`` in grid coordinates (array-axis order).
    color : tuple of 3 float
        Linear RGB colour.
    intensity : float
        Scale of the colour.
    falloff : {"none", "inverse", "inverse_square"}
        Distance attenuation applied in the shading summary.
    id : int
        The light id every ray of this agent carries.
    """

    position: tuple[float, ...]
    color: tuple[float, float, float]
    intensity: float
    falloff: str
    id: int

    @classmethod
    def from_point_light(cls, light: PointLight, light_id: int) -> "LightAgent":
        """The light agent of a validated :class:`warp_mas.PointLight`."""
        return cls(position=tuple(light.position), color=tuple(light.color), intensity=light.intensity,
                   falloff=light.falloff, id=int(light_id))

    def cell(self, grid_shape) -> Cell:
        """The ``(z, y, x)`` cell that holds the light."""
        return light_cell(self.position, grid_shape)

    def emit(self, blackboard: Blackboard, grid_shape) -> int:
        """Write the initial ray data toward every boundary cell to the zone of the light's cell.

        Rays are cast toward the boundary cells in raster order
        (``warp_mas.reference.geometry.boundary_cells``); ray ``k`` carries ``ray_id = k``.

        Parameters
        ----------
        blackboard : Blackboard
            Where the rays are posted (its registered agents are notified on ``run``).
        grid_shape : tuple of int
            ``(ny, nx)`` or ``(nz, ny, nx)``, with as many axes as the light's position.

        Returns
        -------
        int
            The number of rays emitted.
        """
        grid_shape = tuple(int(n) for n in grid_shape)
        if len(grid_shape) != len(self.position):
            raise ValueError(f"grid_shape {grid_shape} has {len(grid_shape)} axes but light {self.id} "
                             f"has position {self.position} with {len(self.position)} components")
        start = self.cell(grid_shape)
        origin = lifted_point(self.position)
        destinations = boundary_cells(grid_shape)
        for ray_id, destination in enumerate(destinations):
            blackboard.write(RayData.cast(self.id, ray_id, origin, start, tuple(destination)))
        return len(destinations)

    def falloff_factor(self, distance) -> np.ndarray:
        """Distance attenuation: 1, ``1/max(r, 0.5)`` or ``1/max(r, 0.5)**2`` (float64)."""
        r = np.maximum(np.asarray(distance, np.float64), 0.5)
        if self.falloff == "none":
            return np.ones_like(r)
        if self.falloff == "inverse":
            return 1.0 / r
        if self.falloff == "inverse_square":
            return 1.0 / r**2
        raise ValueError(f"LightAgent.falloff must be one of {FALLOFFS}, got {self.falloff!r}")


# -- object agents ----------------------------------------------------------------------------


class ObjectAgent:
    """A cell of the scene as a knowledge source: it modulates and passes on the rays it gets.

    Parameters
    ----------
    position : tuple of 3 int
        The agent's ``(z, y, x)`` cell, which is also its blackboard zone.
    absorption : array_like, shape ``(3,)``
        Fraction of each RGB channel absorbed over one cell, as float32.
    """

    def __init__(self, position, absorption):
        self.position: Cell = tuple(int(v) for v in position)
        absorption = np.array(absorption, dtype=np.float32).reshape(3)
        absorption.setflags(write=False)
        self.absorption = absorption
        self.transmission = np.float32(1) - absorption

    def __repr__(self) -> str:
        return f"{type(self).__name__}(position={self.position}, absorption={self.absorption.tolist()})"

    def notify(self, blackboard: Blackboard, ray: RayData) -> None:
        """Perception: the blackboard announces ray data in this agent's zone."""
        if self.condition(ray):
            self.action(blackboard, ray)

    def condition(self, ray: RayData) -> bool:
        """The agent contributes to ray data that is in its own zone."""
        return ray.cell == self.position

    def action(self, blackboard: Blackboard, ray: RayData) -> None:
        """Modulate the ray, write it back to this zone, and pass it on if it goes on.

        The ray goes on to the next cell of its Bresenham line unless it has reached its
        destination (it leaves the grid) or no energy is left in any channel.
        """
        modulated = self.modulate(ray)
        blackboard.record(modulated)
        if modulated.has_energy and not modulated.at_destination:
            blackboard.write(modulated.advanced())

    def modulate(self, ray: RayData) -> RayData:
        """The ray after crossing this cell: ``t * (1 - a)`` per channel, in float32."""
        return ray.with_color(ray.color * self.transmission)


class EmptyAgent(ObjectAgent):
    """An empty cell (absorption 0 in every channel): light passes unchanged."""

    def modulate(self, ray: RayData) -> RayData:
        return ray  # t * (1 - 0) == t exactly


class OpaqueAgent(ObjectAgent):
    """An opaque cell (absorption 1 in every channel): all light is absorbed."""

    def modulate(self, ray: RayData) -> RayData:
        return ray.with_color(np.zeros(3, np.float32))  # t * (1 - 1) == 0 exactly


class SemiOpaqueAgent(ObjectAgent):
    """A semi-opaque cell: part of the light is absorbed, per channel (tinted if channels differ)."""


def object_agent_for(position, absorption) -> ObjectAgent:
    """The object agent of one cell, chosen from its absorption.

    All channels 0 gives an :class:`EmptyAgent`, all 1 an :class:`OpaqueAgent`, anything else
    a :class:`SemiOpaqueAgent`.
    """
    absorption = np.asarray(absorption, dtype=np.float32).reshape(3)
    if np.all(absorption == 0):
        return EmptyAgent(position, absorption)
    if np.all(absorption == 1):
        return OpaqueAgent(position, absorption)
    return SemiOpaqueAgent(position, absorption)


# -- the control agent and the shading summary ------------------------------------------------


@dataclass
class ReferenceResult:
    """What the reference propagation returns.

    Attributes
    ----------
    shading : ndarray of float32, shape ``grid + (3,)``
        The hard shadings combined by ``combine``.
    per_light : ndarray of float32, shape ``(n_lights,) + grid + (3,)``
        Each light's hard shading.
    transmittance_sum : ndarray of float64, shape ``(n_lights,) + grid + (3,)``
        Sum of the transmittances each light's rays recorded per cell (summed in float64).
    ray_count : ndarray of int64, shape ``(n_lights,) + grid``
        Rays of each light recorded per cell.
    steps : int
        Cells visited by all rays of all lights (the number of notifications delivered).
    blackboard : Blackboard
        The final blackboard, with every zone's records.
    method, combine : str
        How it was computed.
    """

    shading: np.ndarray
    per_light: np.ndarray
    transmittance_sum: np.ndarray
    ray_count: np.ndarray
    steps: int
    blackboard: Blackboard
    method: str = "bresenham"
    combine: str = "mean"


class ControlAgent:
    """The user's interface to the system: it sets up the blackboard and the agents, starts the
    ray casting and turns the final blackboard into shading (section 3.4, Figure 10).

    Parameters
    ----------
    scene : warp_mas.Scene
        The absorption grid and the point lights.
    """

    def __init__(self, scene: Scene):
        if not isinstance(scene, Scene):
            raise TypeError(f"scene must be a warp_mas.Scene, got {type(scene).__name__}")
        self.scene = scene
        self.grid_shape = scene.shape
        self.blackboard = Blackboard(self.grid_shape)
        absorption = scene.absorption.reshape(self.blackboard.volume_shape + (3,))
        self.object_agents = []
        for position in np.ndindex(*self.blackboard.volume_shape):
            agent = object_agent_for(position, absorption[position])
            self.blackboard.register(agent)
            self.object_agents.append(agent)
        self.light_agents = [LightAgent.from_point_light(light, k) for k, light in enumerate(scene.lights)]

    def propagate(self) -> int:
        """Let every light agent emit, then run the blackboard until no ray is active.

        Returns
        -------
        int
            Cells visited by all rays.
        """
        for light in self.light_agents:
            light.emit(self.blackboard, self.grid_shape)
        return self.blackboard.run()

    def shade(self, combine: str = "mean"):
        """Summarise the blackboard into hard shadings per light and combine them.

        Returns
        -------
        shading, per_light, transmittance_sum, ray_count : ndarray
            As in :class:`ReferenceResult`.
        """
        n_lights = len(self.light_agents)
        grid = self.grid_shape
        transmittance_sum, ray_count = self.blackboard.summarize(n_lights)
        transmittance_sum = transmittance_sum.reshape((n_lights,) + grid + (3,))
        ray_count = ray_count.reshape((n_lights,) + grid)
        lit = ray_count > 0
        mean_transmittance = np.where(lit[..., None], transmittance_sum / np.maximum(ray_count, 1)[..., None], 0.0)
        centres = cell_centres(grid)
        per_light = np.zeros((n_lights,) + grid + (3,), np.float64)
        for light in self.light_agents:
            r = np.linalg.norm(centres - np.asarray(light.position, np.float64), axis=-1)
            emitted = light.intensity * np.asarray(light.color, np.float64)
            per_light[light.id] = emitted * light.falloff_factor(r)[..., None] * mean_transmittance[light.id]
        shading = per_light.mean(axis=0) if combine == "mean" else per_light.sum(axis=0)
        return shading.astype(np.float32), per_light.astype(np.float32), transmittance_sum, ray_count


def reference_propagate(scene: Scene, *, method: str | None = None, combine: str | None = None) -> ReferenceResult:
    """Propagate the scene's lights through its grid with the literal multi-agent system.

    Parameters
    ----------
    scene : warp_mas.Scene
        A 2D or 3D scene (small grids: this is pure Python).
    method : {"bresenham"}, optional
        The only method of the paper. Defaults to ``scene.render["method"]``, else
        ``"bresenham"``.
    combine : {"mean", "sum"}, optional
        How the per-light hard shadings combine. Defaults to ``scene.render["combine"]``, else
        ``"mean"``.

    Returns
    -------
    ReferenceResult

    Raises
    ------
    TypeError
        If ``scene`` is not a :class:`warp_mas.Scene`.
    ValueError
        If ``method`` or ``combine`` is not one of the values above.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a warp_mas.Scene, got {type(scene).__name__}")
    render = scene.render or {}
    method = render.get("method", "bresenham") if method is None else method
    combine = render.get("combine", "mean") if combine is None else combine
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS} for the reference propagation, got {method!r}")
    if combine not in COMBINES:
        raise ValueError(f"combine must be one of {COMBINES}, got {combine!r}")
    control = ControlAgent(scene)
    steps = control.propagate()
    shading, per_light, transmittance_sum, ray_count = control.shade(combine)
    return ReferenceResult(shading=shading, per_light=per_light, transmittance_sum=transmittance_sum,
                           ray_count=ray_count, steps=steps, blackboard=control.blackboard,
                           method=method, combine=combine)
