"""Zone shapes behind one protocol (:class:`ZoneShape`): what the policies, the threat
test and the simulator's metrics ask of a danger or no-fly boundary.

:func:`shape_of` picks the class for a :class:`~companion.types.Zone` by its
:attr:`~companion.types.Zone.kind` from :data:`SHAPES`: a circle, an ellipse or a
polygon (an exclusion polygon, or with ``inclusion`` a fence to stay inside), each in
its own module, whose :meth:`ZoneShape.of` reads the zone's fields it owns. A new
kind of zone is one more :class:`ZoneShape` module, its entry here and its name in
:data:`companion.types.ZoneKind`.
"""

from __future__ import annotations

import numpy as np

from companion.types import FloatArray, Zone, ZoneKind
from companion.zones.base import ZoneShape
from companion.zones.circle import Circle
from companion.zones.ellipse import Ellipse
from companion.zones.polygon import Polygon, circle_boundary, polygon_problem, polygon_zone

__all__ = [
    "SHAPES",
    "Circle",
    "Ellipse",
    "Polygon",
    "ZoneShape",
    "circle_boundary",
    "danger_shape",
    "in_collision_cone",
    "nofly_shape",
    "polygon_problem",
    "polygon_zone",
    "shape_of",
    "signed_distance",
]


#: The zone shapes by :attr:`~companion.types.Zone.kind`.
SHAPES: dict[ZoneKind, type[ZoneShape]] = {cls.kind: cls for cls in (Circle, Ellipse, Polygon)}


def shape_of(zone: Zone, radius: float) -> ZoneShape:
    """The zone's boundary of (semi-major) ``radius`` (:meth:`ZoneShape.of` of its
    shape): a circle or an ellipse of the zone's axis ratio and orientation; for a
    polygon, the polygon grown by ``radius - r_nofly``."""
    return SHAPES[zone.kind].of(zone, radius)


def danger_shape(zone: Zone) -> ZoneShape:
    """The danger boundary (what the policies keep out of)."""
    return shape_of(zone, zone.r_danger)


def nofly_shape(zone: Zone) -> ZoneShape:
    """The no-fly boundary."""
    return shape_of(zone, zone.r_nofly)


def signed_distance(zone: Zone, radius: float, point: FloatArray, t: float | None = None) -> float:
    """Signed Euclidean distance from ``point`` to the zone's boundary of ``radius``,
    negative inside; ``t`` selects the predicted centre (default: the observation time)."""
    centre = zone.centre_at(zone.time if t is None else t)
    return shape_of(zone, radius).signed_distance(np.asarray(point, dtype=float) - centre)


def in_collision_cone(rel_pos: FloatArray, rel_vel: FloatArray, zone: Zone, radius: float) -> bool:
    """Collision predicted for the zone at ``rel_pos`` (centre - UAV) and the UAV's
    velocity relative to it ``rel_vel``, against the boundary of ``radius`` (Fig. 1)."""
    rel = -np.asarray(rel_pos, dtype=float)
    return shape_of(zone, radius).in_cone(rel, np.asarray(rel_vel, dtype=float))
