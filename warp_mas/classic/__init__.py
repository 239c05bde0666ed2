"""The paper's comparison methods in 2D, shadow mapping and shadow volumes: hard shadows that
treat every non-empty (semi-opaque included) cell as opaque, as the classic methods do."""

from .shadow_map import depth_map, shadow_map, shadow_map_visibility
from .shadow_volume import ClassicResult, occluder_mask, shadow_volume, shadow_volume_visibility

__all__ = ["shadow_map", "shadow_volume", "ClassicResult", "depth_map", "shadow_map_visibility",
           "shadow_volume_visibility", "occluder_mask"]
