"""The blackboard and the ray data it holds, written literally after the paper (section 3).

Map to the paper
----------------
* **Knowledge data** (sections 3 and 3.4, Figure 9): :class:`RayData`, the "light ray data"
  that light agents create and object agents modulate: the light's id, the current colour, the
  direction of the light, the destination object agent, the current position of the ray and the
  Bresenham variables (section 3, "the object agent has internal properties such as light color
  absorption, intensity, ray direction, Bresenham variables and Id's"; here the Bresenham
  variables travel with the ray, so that any agent can continue it).
* **Blackboard** (section 3.2): :class:`Blackboard`, the central repository, "divided into
  zones of the same size as a grid where each zone is a piece of the whole scene" (section 3.4).
  One zone per grid cell.
* **Control policy** (sections 3.2 and 3.4, Figure 10): a registry zone -> object agent that
  "can be accessed only by the BB". Each object agent "is logged into the control policy located
  in the BB based on its position" (:meth:`Blackboard.register`).
* **Implicit invocation** (section 3.3): "when new information is added to the BB, it notifies
  the registered object agent in the control policy", with no polling
  (:meth:`Blackboard.write`). The writer of a ray never names the agent that will handle it.
  Notifications are queued as events and dispatched by :meth:`Blackboard.run` in a loop, not by
  recursion, so that a ray crossing thousands of cells does not hit Python's recursion limit.
* **Shading computation** (section 3, step 3): "the BB containing one or more ray data for each
  object agent's position is processed to leave only one ray data for each object agent's
  position" (:meth:`Blackboard.summarize`).

Every position is a ``(z, y, x)`` cell index; a 2D grid ``(ny, nx)`` is the one-cell-thick
volume ``(1, ny, nx)`` with ``z = 0``, as in the Warp kernels (``warp_mas.rays``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from .geometry import lifted_shape as volume_shape

Cell = tuple[int, int, int]


@dataclass(frozen=True, eq=False)
class RayData:
    """One light ray as it stands in one zone of the blackboard (the paper's "light ray data").

    Instances are immutable snapshots: modulating or advancing a ray makes a new one, so the
    records the blackboard keeps never change afterwards.

    Attributes
    ----------
    light_id : int
        Index of the light agent that emitted the ray.
    ray_id : int
        Index of the ray's destination in ``warp_mas.reference.geometry.boundary_cells``.
    color : ndarray of float32, shape ``(3,)``
        Current transmittance per RGB channel, ``(1, 1, 1)`` at emission. The light's colour
        and intensity are *not* applied here; they scale the shading summary.
    direction : tuple of 3 float
        Unit vector ``(z, y, x)`` from the light's position toward the centre of the
        destination cell; zeros when the two coincide.
    destination : tuple of 3 int
        The boundary cell the ray is cast toward, ``(z, y, x)``.
    cell : tuple of 3 int
        The cell (zone) the ray is in now, ``(z, y, x)``.
    deltas : tuple of 3 int
        Bresenham ``d_i = |destination_i - start_i|``.
    signs : tuple of 3 int
        Bresenham ``s_i = sign(destination_i - start_i)``.
    n : int
        Bresenham step count, ``max_i d_i``; the ray visits ``n + 1`` cells.
    errors : tuple of 3 int
        Bresenham error terms, ``e_i = 2 d_i - n`` at the start cell.
    step : int
        How many Bresenham steps were taken to reach ``cell`` (0 at the start cell).
    """

    light_id: int
    ray_id: int
    color: np.ndarray
    direction: tuple[float, float, float]
    destination: Cell
    cell: Cell
    deltas: Cell
    signs: Cell
    n: int
    errors: Cell
    step: int = 0

    @classmethod
    def cast(cls, light_id: int, ray_id: int, light_position, start: Cell, destination: Cell) -> "RayData":
        """The initial ray data of a ray from ``start`` toward ``destination``.

        Sets up the N-D Bresenham without a major axis: ``d_i = |end_i - start_i|``,
        ``s_i = sign(end_i - start_i)``, ``n = max_i d_i`` and ``e_i = 2 d_i - n`` for every axis.

        Parameters
        ----------
        light_id, ray_id : int
            Identifiers carried by the ray.
        light_position : sequence of 3 float
            The light's continuous position ``(z, y, x)`` (a 2D light lifted to ``z = 0.5``),
            used only for :attr:`direction`.
        start, destination : sequence of 3 int
            The light's cell and the boundary cell, ``(z, y, x)``.
        """
        start = tuple(int(v) for v in start)
        destination = tuple(int(v) for v in destination)
        offsets = [end - begin for begin, end in zip(start, destination)]
        deltas = tuple(abs(o) for o in offsets)
        signs = tuple((o > 0) - (o < 0) for o in offsets)
        n = max(deltas)
        errors = tuple(2 * d - n for d in deltas)
        towards = np.asarray(destination, np.float64) + 0.5 - np.asarray(light_position, np.float64)
        length = float(np.linalg.norm(towards))
        direction = tuple(float(v) for v in (towards / length if length > 0 else np.zeros(3)))
        return cls(light_id=int(light_id), ray_id=int(ray_id), color=np.ones(3, np.float32),
                   direction=direction, destination=destination, cell=start, deltas=deltas,
                   signs=signs, n=n, errors=errors, step=0)

    @property
    def at_destination(self) -> bool:
        """Whether the ray is in its destination cell (it leaves the grid after this cell)."""
        return self.cell == self.destination

    @property
    def has_energy(self) -> bool:
        """Whether any channel of the transmittance is still non-zero."""
        return bool(np.any(self.color != 0))

    def with_color(self, color) -> "RayData":
        """The same ray with its transmittance replaced by ``color`` (as float32)."""
        color = np.array(color, dtype=np.float32)
        color.setflags(write=False)
        return replace(self, color=color)

    def advanced(self) -> "RayData":
        """The ray after one Bresenham step: in the next cell of its line.

        For each axis ``i``: if ``e_i > 0`` then ``p_i += s_i`` and ``e_i -= 2n``; then
        ``e_i += 2 d_i``.

        Raises
        ------
        ValueError
            If the ray is already at its destination.
        """
        if self.step >= self.n:
            raise ValueError(f"ray {self.ray_id} of light {self.light_id} is already at its destination "
                             f"{self.destination}; it cannot advance")
        cell = list(self.cell)
        errors = list(self.errors)
        for axis in range(3):
            if errors[axis] > 0:
                cell[axis] += self.signs[axis]
                errors[axis] -= 2 * self.n
            errors[axis] += 2 * self.deltas[axis]
        return replace(self, cell=tuple(cell), errors=tuple(errors), step=self.step + 1)

    def __post_init__(self):
        color = np.array(self.color, dtype=np.float32).reshape(3)
        color.setflags(write=False)
        object.__setattr__(self, "color", color)


class KnowledgeSource(Protocol):
    """What the blackboard needs of an object agent: a position and a way to be notified."""

    position: Cell

    def notify(self, blackboard: "Blackboard", ray: RayData) -> None:
        ...


class Blackboard:
    """The shared repository of ray data, one zone per grid cell, with its control policy.

    Parameters
    ----------
    grid_shape : tuple of int
        ``(ny, nx)`` or ``(nz, ny, nx)``; zones are addressed as ``(z, y, x)``, with ``z = 0``
        for a 2D grid.

    Notes
    -----
    Two kinds of writes reach a zone:

    * :meth:`write` posts ray data *arriving* in a zone. It is an event: the blackboard queues a
      notification for the object agent its control policy holds for that zone.
    * :meth:`record` is the agent's action output (Figure 6): the ray as modulated by the agent,
      written back to the agent's own zone. It is knowledge data, kept for the shading
      summary, and notifies no one.
    """

    def __init__(self, grid_shape):
        grid_shape = tuple(int(n) for n in grid_shape)
        if len(grid_shape) not in (2, 3) or min(grid_shape) < 1:
            raise ValueError(f"grid_shape must be (ny, nx) or (nz, ny, nx) with every size >= 1, got {grid_shape}")
        self.grid_shape = grid_shape
        self.volume_shape = volume_shape(grid_shape)
        nz, ny, nx = self.volume_shape
        #: Knowledge data: the modulated ray data recorded in each zone, in arrival order.
        self._zones: dict[Cell, list[RayData]] = {
            (z, y, x): [] for z in range(nz) for y in range(ny) for x in range(nx)
        }
        #: Control policy: zone -> the object agent registered for it. Only the blackboard reads it.
        self._control_policy: dict[Cell, KnowledgeSource] = {}
        #: Pending notifications (implicit invocation events): rays that arrived in a zone.
        self._events: deque[RayData] = deque()
        self._dispatched = 0

    # -- zones -----------------------------------------------------------------------------

    def zone(self, position) -> Cell:
        """Return ``position`` as a ``(z, y, x)`` zone key, or raise if it is outside the grid."""
        cell = tuple(int(v) for v in position)
        if cell not in self._zones:
            raise ValueError(f"zone {tuple(position)} is outside the blackboard of shape "
                             f"{self.volume_shape} (z, y, x)")
        return cell

    def records(self, position) -> tuple[RayData, ...]:
        """The modulated ray data recorded in one zone, in the order it was written."""
        return tuple(self._zones[self.zone(position)])

    # -- control policy --------------------------------------------------------------------

    def register(self, agent: KnowledgeSource) -> None:
        """Log an object agent into the control policy, under the zone of its position.

        Raises
        ------
        ValueError
            If the position is outside the grid or the zone already has an agent.
        """
        cell = self.zone(agent.position)
        if cell in self._control_policy:
            raise ValueError(f"zone {cell} already has a registered agent "
                             f"({type(self._control_policy[cell]).__name__})")
        self._control_policy[cell] = agent

    # -- implicit invocation ---------------------------------------------------------------

    def write(self, ray: RayData) -> None:
        """Post ray data arriving in zone ``ray.cell``; its registered agent will be notified.

        The notification is queued and delivered by :meth:`run`.

        Raises
        ------
        ValueError
            If the zone is outside the grid or no agent is registered for it.
        """
        cell = self.zone(ray.cell)
        if cell not in self._control_policy:
            raise ValueError(f"no object agent is registered for zone {cell}; cannot deliver ray "
                             f"{ray.ray_id} of light {ray.light_id}")
        self._events.append(ray)

    def record(self, ray: RayData) -> None:
        """Keep the modulated ray data an agent writes back to its zone ``ray.cell``."""
        self._zones[self.zone(ray.cell)].append(ray)

    @property
    def active_rays(self) -> int:
        """Rays posted to a zone whose agent has not been notified yet."""
        return len(self._events)

    @property
    def dispatched(self) -> int:
        """Notifications delivered so far (one per cell a ray visited)."""
        return self._dispatched

    def run(self) -> int:
        """Notify registered agents of arriving rays until no ray is active.

        Returns
        -------
        int
            The number of notifications delivered by this call.
        """
        delivered = 0
        while self._events:
            ray = self._events.popleft()
            self._control_policy[ray.cell].notify(self, ray)
            delivered += 1
        self._dispatched += delivered
        return delivered

    # -- shading computation ---------------------------------------------------------------

    def summarize(self, n_lights: int) -> tuple[np.ndarray, np.ndarray]:
        """Reduce every zone's records to one summary per light (step 3 of the paper).

        Parameters
        ----------
        n_lights : int
            Number of light agents; every record's ``light_id`` must be below it.

        Returns
        -------
        transmittance_sum : ndarray of float64, shape ``(n_lights, nz, ny, nx, 3)``
            Sum of the recorded transmittances per light and zone (summed in float64).
        ray_count : ndarray of int64, shape ``(n_lights, nz, ny, nx)``
            Number of records per light and zone.
        """
        transmittance_sum = np.zeros((n_lights,) + self.volume_shape + (3,), np.float64)
        ray_count = np.zeros((n_lights,) + self.volume_shape, np.int64)
        for cell, rays in self._zones.items():
            for ray in rays:
                if not 0 <= ray.light_id < n_lights:
                    raise ValueError(f"zone {cell} holds a ray of light {ray.light_id}, "
                                     f"but n_lights is {n_lights}")
                transmittance_sum[(ray.light_id,) + cell] += ray.color
                ray_count[(ray.light_id,) + cell] += 1
        return transmittance_sum, ray_count
