"""A road: centre line, surface, paved width, shoulders and tyre-road friction."""

from __future__ import annotations

import dataclasses
import math

from rcvsim.paths.path import Path, Projection
from rcvsim.road.surface import RoadSurface
from rcvsim.util.errors import InputError
from rcvsim.util.numbers import real_number


class RoadError(InputError):
    """A road definition is invalid; the message names the field."""


@dataclasses.dataclass(frozen=True, eq=False)
class Road:
    """The road a plant drives on.

    width_m: paved width centred on the centre line; shoulder_m: drivable margin on each side
    beyond the paved edge (and the run-off allowed past either end of the path); friction:
    peak tyre-road friction coefficient (0.9 is dry asphalt).
    """

    centreline: Path
    surface: RoadSurface
    width_m: float = 7.0
    shoulder_m: float = 1.5
    friction: float = 0.9

    def __post_init__(self) -> None:
        if not isinstance(self.centreline, Path):
            raise RoadError(f"centreline: expected a rcvsim.paths.path.Path, got "
                            f"{type(self.centreline).__name__}")
        for name, positive in (("width_m", True), ("shoulder_m", False), ("friction", True)):
            value = real_number(getattr(self, name), name=name, error=RoadError,
                                positive=positive, nonnegative=not positive)
            object.__setattr__(self, name, value)

    @property
    def half_width_m(self) -> float:
        return 0.5 * self.width_m

    def lateral_offset_m(self, x_m: float, y_m: float, *,
                         hint_index: int | None = None) -> Projection:
        """Projection of (x, y) on the centre line (signed lateral offset, left positive)."""
        return self.centreline.project(x_m, y_m, hint_index=hint_index)

    def is_on_road(self, x_m: float, y_m: float, *, hint_index: int | None = None) -> bool:
        """Within width/2 + shoulder of the centre line and at most shoulder past either end
        (measured along the end tangent; the lateral limit is then perpendicular to it)."""
        return self.locate(x_m, y_m, hint_index=hint_index)[0]

    def locate(self, x_m: float, y_m: float, *,
               hint_index: int | None = None) -> tuple[bool, Projection]:
        """(is_on_road, projection on the centre line); pass the last projection's index as
        hint_index to search only near it, as a plant tracking its car does every step."""
        path = self.centreline
        proj = path.project(x_m, y_m, hint_index=hint_index)
        limit = self.half_width_m + self.shoulder_m
        for at_end, index, sign in ((proj.s_m <= 0.0, 0, -1.0),
                                    (proj.s_m >= path.length_m, path.num_points - 1, 1.0)):
            if not at_end:
                continue
            heading = float(path.heading_rad[index])
            tx, ty = math.cos(heading), math.sin(heading)
            rx = x_m - float(path.points_xy[index, 0])
            ry = y_m - float(path.points_xy[index, 1])
            along = sign * (rx * tx + ry * ty)
            if along > 0.0:
                return along <= self.shoulder_m and abs(tx * ry - ty * rx) <= limit, proj
        return proj.distance_m <= limit, proj
