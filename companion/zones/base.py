"""The zone-shape protocol: what guidance asks of a danger or no-fly boundary.

A :class:`ZoneShape` is one boundary of a :class:`~companion.types.Zone` (its danger
or no-fly boundary, possibly grown by a margin) together with the zone's motion.
Geometry works on offsets ``rel = p - c`` from the zone's centre ``c`` at the time
in question, so a caller predicting centres over a horizon (:meth:`ZoneShape.track`)
evaluates every waypoint against its own centre.

Every method is answerable by any closed shape: circles and ellipses implement them
through the map to the unit circle (:mod:`companion.zones.ellipse`); polygons and
inclusion fences through their exact signed distance (:mod:`companion.zones.polygon`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from companion.types import FloatArray, Zone, ZoneKind


class ZoneShape(ABC):
    """One boundary of a moving zone: motion, exact distance, the collision cone (Fig. 1),
    and the smooth level function the optimisers use."""

    __slots__ = ("zone",)

    #: The :attr:`~companion.types.Zone.kind` this class draws
    #: (:data:`companion.zones.SHAPES`).
    kind: ClassVar[ZoneKind]

    def __init__(self, zone: Zone) -> None:
        self.zone = zone

    @classmethod
    @abstractmethod
    def of(cls, zone: Zone, radius: float) -> ZoneShape:
        """The zone's boundary of (semi-major) ``radius`` (its ``r_danger`` or
        ``r_nofly``), from the fields of the zone this shape owns."""

    # -- motion: the zone's constant-velocity model
    def centre_at(self, t: float) -> FloatArray:
        """The centre predicted at time ``t``."""
        return self.zone.centre_at(t)

    def track(self, t: float, steps: NDArray[np.floating[Any]]) -> FloatArray:
        """Centres at ``t + steps`` (shape (len(steps), 2)), e.g. every waypoint time."""
        return self.centre_at(t) + np.outer(steps, self.zone.velocity)

    # -- geometry
    @abstractmethod
    def grown(self, margin: float) -> ZoneShape:
        """This boundary pushed ``margin`` metres outwards (the constrained policy's)."""

    @abstractmethod
    def signed_distance(self, rel: FloatArray) -> float:
        """Exact Euclidean distance from the offset ``rel`` to the boundary, negative inside."""

    def signed_distance_xy(self, rx: float, ry: float) -> float:
        """:meth:`signed_distance` of the offset ``(rx, ry)`` given as python floats (the
        simulator samples the clearance at every physics step)."""
        return self.signed_distance(np.array([rx, ry]))

    @abstractmethod
    def level(self, rel: FloatArray) -> FloatArray:
        """A smooth level function over offsets ``(..., 2)``: below 1 inside, 1 on the
        boundary, growing outwards (the unit-circle radius for an ellipse)."""

    @abstractmethod
    def level_and_gradient(self, rel: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`level` of offsets ``(n, 2)`` and its gradient wrt the offsets ``(n, 2)``."""

    @abstractmethod
    def clearance_bound(self, rel: FloatArray) -> float:
        """A lower bound on the distance to the boundary from the offset ``rel`` (shape
        (1, 2)) outside it (zones that cannot be reached need not be constrained)."""

    def range_to(self, rel: FloatArray) -> float:
        """How far the zone is for the obstacle sensor's range (``guidance`` keeps zones
        within it): the centre's distance (the paper's reading of the sensor range)."""
        return float(np.hypot(rel[0], rel[1]))

    @abstractmethod
    def time_to_collision(self, rel: FloatArray, rel_vel: FloatArray) -> float | None:
        """The collision-cone test of Fig. 1 for the UAV at offset ``rel`` with velocity
        ``rel_vel`` relative to the zone: None if no collision is predicted, else the
        time to reach the boundary at the current closing speed (0 inside)."""

    def in_cone(self, rel: FloatArray, rel_vel: FloatArray) -> bool:
        """Collision predicted: inside, or the relative velocity in the collision cone."""
        return self.time_to_collision(rel, rel_vel) is not None

    @abstractmethod
    def separation(self, rel: FloatArray) -> FloatArray:
        """The distance from the centre the escape (17)-(19) maximises, over offsets
        ``(..., 2)``: Euclidean for a circle, ordered like the distance near the zone."""

    # -- scalar forms for the penalty's inner loop (python floats, no arrays)
    @abstractmethod
    def approx_distance(self, rx: float, ry: float) -> tuple[float, float, float, float]:
        """``(d, gx, gy, gn)``: the signed distance from the offset ``(rx, ry)`` to the
        boundary to first order (exact for a circle) and the outward direction
        ``(gx, gy) / gn`` along which it grows."""

    def distance_and_gradient(self, rx: float, ry: float) -> tuple[float, float, float]:
        """``(d, dd/drx, dd/dry)``: :meth:`approx_distance` and its gradient (the penalty's
        adjoint). Here the outward direction, exact where the distance is Euclidean
        (circles, polygons); an ellipse differentiates its first-order distance."""
        d, gx, gy, gn = self.approx_distance(rx, ry)
        return d, gx / gn, gy / gn

    @abstractmethod
    def closing_in_cone(self, rx: float, ry: float, vx: float, vy: float) -> bool:
        """:meth:`in_cone` for a point outside at offset ``(rx, ry)`` with relative
        velocity ``(vx, vy)``, in scalar arithmetic."""
