"""The companion's own fallback: the loiter point ArduPlane circles if the companion falls
silent or releases the bank.

ArduPlane in GUIDED keeps a guided waypoint (where GUIDED was entered, unless moved by
MAV_CMD_DO_REPOSITION) and flies to it, then circles it at WP_LOITER_RAD, once the forced
roll lapses (3 s after the last SET_ATTITUDE_TARGET). After a long track that point can
lie across a no-fly zone, so the companion keeps it on a *safe point*: near the target
estimate and outside every danger zone by the loiter radius plus the guidance margin
(:func:`safe_point`, pure). :class:`FallbackPoint` decides when the point has moved
enough to be sent again (:data:`MOVE_M`), not every cycle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydantic import Field

from companion.types import Zone, section
from companion.zones import danger_shape

__all__ = ["MOVE_M", "FallbackPoint", "FallbackSettings", "safe_point"]

#: A new loiter point is sent when it moved more than this (m), or half the loiter radius
#: if that is less.
MOVE_M = 50.0
#: Push-out passes over the zones (a point pushed out of one zone may land in another).
_PASSES = 8
_SLACK_M = 1.0  # pushed this far beyond the required clearance
_RING_STEP_M, _RING_MAX_M, _RING_POINTS = 10.0, 5000.0, 36  # the fallback search


@section
class FallbackSettings:
    """The companion's own fallback: where ArduPlane circles once no bank is forced (the
    companion silent or dead, or the target lost)."""

    reposition: bool = Field(default=True, description="While commanding, keep ArduPlane's "
                             "guided waypoint (MAV_CMD_DO_REPOSITION) on a safe loiter point "
                             "near the target estimate, outside every danger zone by the "
                             "loiter radius plus `guidance.margin_m`; on target lost, release "
                             "the bank and loiter there. `false`: ArduPlane circles where "
                             "GUIDED was entered, and a lost target is flown wings level.")
    loiter_radius_m: float = Field(default=80.0, gt=0, le=5000, description="m, the "
                                   "autopilot's WP_LOITER_RAD: the radius ArduPlane circles "
                                   "the point at (ArduPlane 4.1 ignores the radius sent with "
                                   "DO_REPOSITION; 80 m is its SITL plane.parm value, the "
                                   "firmware default is 60 m). Set it to the aircraft's value.")
    altitude_m: float | None = Field(default=None, ge=-500, le=20000, description="m above "
                                     "mean sea level (DO_REPOSITION's GLOBAL_INT frame), the "
                                     "altitude every loiter point carries. `null`: the "
                                     "aircraft's altitude at the GUIDED hand-over, held until "
                                     "the next hand-over (never the current one: height lost "
                                     "in turns would never be recovered).")


def safe_point(near: tuple[float, float], zones: Sequence[Zone], t: float,
               clearance_m: float) -> tuple[float, float]:
    """A point near ``near`` (north, east) outside every danger zone grown by
    ``clearance_m`` (at time ``t``): ``near`` itself when it is clear, else pushed out
    along the outward direction, else the nearest clear point of rings around it. The
    loiter circle around the result stays outside each zone by the margin when
    ``clearance_m`` is the loiter radius plus the margin."""
    p = np.array([float(near[0]), float(near[1])])
    shapes = [danger_shape(z).grown(clearance_m) for z in zones]
    for _ in range(_PASSES):
        moved = False
        for shape in shapes:
            rel = p - shape.centre_at(t)
            d = shape.signed_distance(rel)
            if d >= 0.0:
                continue
            _, gx, gy, gn = shape.approx_distance(float(rel[0]), float(rel[1]))
            if gn <= 1e-9 or not math.isfinite(gn):  # at the centre: push north
                gx, gy, gn = 1.0, 0.0, 1.0
            p = p + (-d + _SLACK_M) * np.array([gx, gy]) / gn
            moved = True
        if not moved:
            return float(p[0]), float(p[1])
    # Overlapping zones can bounce the push between them: the nearest clear point of
    # rings around ``near`` instead.
    centre = np.array([float(near[0]), float(near[1])])
    angles = np.linspace(0.0, 2.0 * math.pi, _RING_POINTS, endpoint=False)
    for r in np.arange(_RING_STEP_M, _RING_MAX_M + 1.0, _RING_STEP_M):
        for a in angles:
            q = centre + r * np.array([math.cos(a), math.sin(a)])
            if all(sh.signed_distance(q - sh.centre_at(t)) >= 0.0 for sh in shapes):
                return float(q[0]), float(q[1])
    return float(p[0]), float(p[1])  # nowhere clear within reach: the last push


class FallbackPoint:
    """The loiter point last sent, and whether a new one moved enough to send it."""

    def __init__(self, settings: FallbackSettings) -> None:
        self.settings = settings
        self.sent: tuple[float, float] | None = None
        self._altitude: float | None = None  # at the hand-over

    @property
    def threshold_m(self) -> float:
        return min(MOVE_M, 0.5 * self.settings.loiter_radius_m)

    def forget(self) -> None:
        """The autopilot's point is not ours any more (a new GUIDED entry resets it)."""
        self.sent = None
        self._altitude = None

    def altitude(self, current_m: float) -> float:
        """The altitude of the loiter points (AMSL m): ``altitude_m`` when set, else
        ``current_m`` of the first call since :meth:`forget` (the hand-over), held."""
        if self.settings.altitude_m is not None:
            return self.settings.altitude_m
        if self._altitude is None:
            self._altitude = current_m
        return self._altitude

    def update(self, near: tuple[float, float], zones: Sequence[Zone], t: float,
               margin_m: float) -> tuple[float, float] | None:
        """The safe point for ``near`` if it should be sent now (first time, or moved
        more than :attr:`threshold_m`), else None."""
        if not self.settings.reposition:
            return None
        point = safe_point(near, zones, t, self.settings.loiter_radius_m + margin_m)
        last = self.sent
        if last is not None and math.hypot(point[0] - last[0],
                                           point[1] - last[1]) <= self.threshold_m:
            return None
        self.sent = point
        return point
