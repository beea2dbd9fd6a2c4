"""Roads: centre line, surface height field and drivable extent."""

from rcvsim.road.road import Road, RoadError
from rcvsim.road.surface import (
                                 FlatSurface,
                                 InclinedPlane,
                                 PathProfileSurface,
                                 RoadSurface,
                                 SurfaceConfigError,
                                 surface_from_config,
)

__all__ = ["Road", "RoadError", "RoadSurface", "FlatSurface", "InclinedPlane",
           "PathProfileSurface", "SurfaceConfigError", "surface_from_config"]
