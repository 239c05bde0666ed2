"""The paper's multi-agent architecture in plain Python: the oracle the Warp kernels match.

``blackboard`` holds the knowledge data (:class:`RayData`), the zones, the control policy and the
implicit invocation (paper sections 3.2-3.4); ``agents`` holds the light, object and control
agents and the shading summary (sections 3, 3.1 and 3.4). Small grids only.

>>> import numpy as np
>>> from warp_mas.scene import PointLight, Scene
>>> from warp_mas.reference import reference_propagate
>>> scene = Scene(absorption=np.zeros((3, 3, 3)), lights=[PointLight(position=(1.5, 1.5))])
>>> int(reference_propagate(scene).ray_count[0, 1, 1])  # all 8 rays start in the light's cell
8
"""

from .agents import (
    ControlAgent,
    EmptyAgent,
    LightAgent,
    ObjectAgent,
    OpaqueAgent,
    ReferenceResult,
    SemiOpaqueAgent,
    object_agent_for,
    reference_propagate,
)
from .blackboard import Blackboard, RayData

__all__ = [
    "Blackboard",
    "ControlAgent",
    "EmptyAgent",
    "LightAgent",
    "ObjectAgent",
    "OpaqueAgent",
    "RayData",
    "ReferenceResult",
    "SemiOpaqueAgent",
    "object_agent_for",
    "reference_propagate",
]
