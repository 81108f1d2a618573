"""The simulated ArduPlane's geofence: ``AC_Fence`` checks, breaches and the return point.

Follows ``libraries/AC_Fence/AC_Fence.cpp`` with the ``FENCE_*`` parameters of
:mod:`sim_autopilot.autopilot.params`:

* The fence types in play are ``FENCE_TYPE`` (Plane's default: the polygon fence only)
  while ``FENCE_ENABLE`` is set, and only those present (``AC_Fence::present()``): the
  polygon fence is present when fence items are loaded (the sim serves its static
  obstacles with ``--fence``: exclusion circles, exclusion polygons and inclusion
  polygons); it is breached inside any exclusion or outside any inclusion polygon
  (``AC_PolyFence_loader::breached()``, FENCE_OPTIONS' union bit clear); the circle about home
  (``FENCE_RADIUS``) and the altitude limits (``FENCE_ALT_MAX`` / ``FENCE_ALT_MIN``) are
  always present. The minimum-altitude fence arms itself once the vehicle is
  ``FENCE_MARGIN`` above it (``auto_enable_fence_floor()``).
* :meth:`SimFence.check` is ``AC_Fence::check()``: a breach of a type is recorded once
  (``record_breach()``: breach time, count); the circle fence re-fires 100 m further
  out and the ceiling 20 m higher (Plane's backup fences); a type clears when the
  vehicle is back inside.
* :meth:`SimFence.location_within` is ``check_destination_within_fence()`` (what
  DO_REPOSITION refuses), :meth:`SimFence.return_point` the target of
  ``Plane::fence_check()``'s GUIDED action: the polygon fence's return point (no
  FENCE_RETURN_POINT item is loaded, so with an inclusion polygon the centre of its
  bounding box, ``AC_PolyFence_loader::calculate_centroid()``), else home; at ``FENCE_RET_ALT``
  above home if set, else half way between the safe minimum and maximum altitudes, or
  ``RTL_ALTITUDE`` when those are inconsistent.

What the vehicle then does about a breach is the mode machine's
(:meth:`sim_autopilot.autopilot.modes.GuidedModeMachine.fence_check`). Altitudes are metres above
home; positions local NED metres with home at the origin.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from sim_autopilot.autopilot.params import (
    FENCE_TYPE_ALT_MAX,
    FENCE_TYPE_ALT_MIN,
    FENCE_TYPE_CIRCLE,
    FENCE_TYPE_POLYGON,
    ParamTable,
)

#: Plane's backup-fence distances (AC_FENCE_CIRCLE_RADIUS_BACKUP_DISTANCE, _ALT_MAX_...).
CIRCLE_BACKUP_M = 100.0
ALT_MAX_BACKUP_M = 20.0
# FENCE_BREACH (common.xml): what FENCE_STATUS.breach_type says.
FENCE_BREACH_NONE = 0
FENCE_BREACH_MINALT = 1
FENCE_BREACH_MAXALT = 2
FENCE_BREACH_BOUNDARY = 3
_NAMES = ((FENCE_TYPE_ALT_MAX, "Max Alt"), (FENCE_TYPE_CIRCLE, "Circle"),
          (FENCE_TYPE_POLYGON, "Polygon"), (FENCE_TYPE_ALT_MIN, "Min Alt"))


@dataclass(frozen=True, slots=True)
class ExclusionCircle:
    """A loaded fence item: MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION (centre NED, radius m)."""

    north: float
    east: float
    radius: float

    def contains(self, north: float, east: float) -> bool:
        return math.hypot(north - self.north, east - self.east) < self.radius

    def breached(self, north: float, east: float) -> bool:
        return self.contains(north, east)


@dataclass(frozen=True, slots=True)
class FencePolygon:
    """A loaded polygon: MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION (5002) or, with
    ``inclusion``, _INCLUSION (5001) items; vertices (north, east) in order."""

    vertices: tuple[tuple[float, float], ...]
    inclusion: bool = False

    def contains(self, north: float, east: float) -> bool:
        """``Polygon_outside()`` negated: the even-odd rule."""
        inside = False
        pts = self.vertices
        for (n0, e0), (n1, e1) in zip(pts, pts[1:] + pts[:1], strict=True):
            if (n0 > north) != (n1 > north) and \
                    east < e0 + (north - n0) * (e1 - e0) / (n1 - n0):
                inside = not inside
        return inside

    def breached(self, north: float, east: float) -> bool:
        """Inside an exclusion, outside an inclusion."""
        return self.contains(north, east) != self.inclusion

    def return_point(self) -> tuple[float, float]:
        """``calculate_centroid()``: the middle of the bounding box."""
        ns = [n for n, _ in self.vertices]
        es = [e for _, e in self.vertices]
        return 0.5 * (min(ns) + max(ns)), 0.5 * (min(es) + max(es))


#: One loaded fence item group.
FenceShape = ExclusionCircle | FencePolygon


def fence_names(types: int) -> str:
    """``AC_Fence::get_fence_names()``: "Circle fence", "Max Alt and Polygon fences"."""
    names = [name for bit, name in _NAMES if types & bit]
    if not names:
        return ""
    text = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return text + (" fences" if len(names) > 1 else " fence")


class SimFence:
    """Fence state of one vehicle (see the module docstring)."""

    def __init__(self, params: ParamTable, circles: Iterable[FenceShape] = ()) -> None:
        self.params = params
        self.circles: tuple[FenceShape, ...] = tuple(circles)
        self.breaches = 0
        self.breach_count = 0
        self.breach_time_ms = 0
        self._floor_enabled = False
        #: The backup distance of each breached limit with one (0 = none yet).
        self._backup = {FENCE_TYPE_CIRCLE: 0.0, FENCE_TYPE_ALT_MAX: 0.0}

    # -- configuration -----------------------------------------------------------------

    def load(self, circles: Iterable[FenceShape]) -> None:
        """Replace the polygon fence (the fence items a ground station can download):
        exclusion circles and exclusion or inclusion polygons."""
        self.circles = tuple(circles)

    def disable_floor(self) -> None:
        """``AC_Fence::disable_floor()`` (until the floor arms itself again)."""
        self._floor_enabled = False
        self.breaches &= ~FENCE_TYPE_ALT_MIN

    def _p(self, name: str) -> float:
        return self.params.value(name)

    @property
    def action(self) -> int:
        return int(self._p("FENCE_ACTION"))

    def present(self) -> int:
        """``AC_Fence::present()``: configured types that exist (polygon: if loaded)."""
        mask = FENCE_TYPE_CIRCLE | FENCE_TYPE_ALT_MIN | FENCE_TYPE_ALT_MAX
        if self.circles:
            mask |= FENCE_TYPE_POLYGON
        return int(self._p("FENCE_TYPE")) & mask

    def enabled(self) -> int:
        """``AC_Fence::enabled()``: the enabled types (the floor once it armed itself)."""
        if not self._p("FENCE_ENABLE"):
            return 0
        types = int(self._p("FENCE_TYPE")) & 0x0F
        if not self._floor_enabled:
            types &= ~FENCE_TYPE_ALT_MIN
        return types

    def enabled_present(self) -> int:
        """``get_enabled_fences()``."""
        return self.enabled() & self.present()

    # -- checks ------------------------------------------------------------------------

    def check(self, north: float, east: float, altitude: float, now: float) -> int:
        """``AC_Fence::check()`` at the vehicle's position: bitmask of new breaches."""
        if not self.enabled():
            self.breaches = 0
            self._floor_enabled = False
            return 0
        self.breaches &= self.enabled_present()
        margin = self._p("FENCE_MARGIN")
        new = 0
        on = self.enabled_present()
        if on & FENCE_TYPE_ALT_MAX:
            new |= self._check_alt_max(altitude, now)
        if int(self._p("FENCE_TYPE")) & FENCE_TYPE_ALT_MIN:
            if not self._floor_enabled and altitude >= self._p("FENCE_ALT_MIN") + margin:
                self._floor_enabled = True  # auto_enable_fence_floor()
            if self._floor_enabled and FENCE_TYPE_ALT_MIN & self.present():
                new |= self._simple(FENCE_TYPE_ALT_MIN, altitude <= self._p("FENCE_ALT_MIN"),
                                    now)
        if on & FENCE_TYPE_CIRCLE:
            new |= self._check_circle(math.hypot(north, east), now)
        if on & FENCE_TYPE_POLYGON:
            inside = any(c.breached(north, east) for c in self.circles)
            new |= self._simple(FENCE_TYPE_POLYGON, inside, now)
        return new

    def _simple(self, bit: int, breached: bool, now: float) -> int:
        if breached:
            if not self.breaches & bit:
                self._record(bit, now)
                return bit
            return 0
        self.breaches &= ~bit
        return 0

    def _check_alt_max(self, altitude: float, now: float) -> int:
        return self._check_beyond(FENCE_TYPE_ALT_MAX, altitude, self._p("FENCE_ALT_MAX"),
                                  ALT_MAX_BACKUP_M, now)

    def _check_circle(self, home_distance: float, now: float) -> int:
        return self._check_beyond(FENCE_TYPE_CIRCLE, home_distance, self._p("FENCE_RADIUS"),
                                  CIRCLE_BACKUP_M, now)

    def _check_beyond(self, bit: int, value: float, limit: float, backup_m: float,
                      now: float) -> int:
        """``value`` at or beyond ``limit`` (``AC_Fence::check_fence_alt_max()``,
        ``check_fence_circle()``): a breach when fresh, and again each time it gets
        ``backup_m`` past where the last one was recorded; cleared back inside."""
        if value >= limit:
            backup = self._backup[bit]
            if not self.breaches & bit or (backup and value >= backup):
                self._record(bit, now)
                self._backup[bit] = value + backup_m
                return bit
            return 0
        self.breaches &= ~bit
        self._backup[bit] = 0.0
        return 0

    def _record(self, bit: int, now: float) -> None:
        """``record_breach()``: the breach time is that of the first of a spell."""
        if not self.breaches:
            self.breach_time_ms = round(now * 1000.0)
        self.breach_count = min(self.breach_count + 1, 65500)
        self.breaches |= bit

    def location_within(self, north: float, east: float, altitude: float | None) -> bool:
        """``check_destination_within_fence()``: would a destination be inside the fence?"""
        on = self.enabled_present()
        if altitude is not None:
            if on & FENCE_TYPE_ALT_MAX and altitude > self._p("FENCE_ALT_MAX"):
                return False
            if on & FENCE_TYPE_ALT_MIN and altitude < self._p("FENCE_ALT_MIN"):
                return False
        if on & FENCE_TYPE_CIRCLE and math.hypot(north, east) > self._p("FENCE_RADIUS"):
            return False
        return not (on & FENCE_TYPE_POLYGON and any(c.breached(north, east)
                                                   for c in self.circles))

    def return_point(self) -> tuple[float, float, float]:
        """(north, east, altitude above home) that ``Plane::fence_check()`` returns to."""
        if self._p("FENCE_RET_RALLY"):
            # calc_best_rally_or_home_location(): no rally points here, so home at RTL alt.
            return 0.0, 0.0, self.rtl_altitude()
        ret_alt = self._p("FENCE_RET_ALT")
        margin = self._p("FENCE_MARGIN")
        safe_min = self._p("FENCE_ALT_MIN") + margin
        safe_max = self._p("FENCE_ALT_MAX") - margin
        if ret_alt > 0:
            alt = ret_alt
        elif safe_min >= safe_max:
            alt = self.rtl_altitude()
        else:
            alt = 0.5 * (safe_min + safe_max)
        # No FENCE_RETURN_POINT item: an inclusion polygon's centroid, else home.
        for c in self.circles:
            if isinstance(c, FencePolygon) and c.inclusion:
                return (*c.return_point(), alt)
        return 0.0, 0.0, alt

    def rtl_altitude(self) -> float:
        return self._p("RTL_ALTITUDE")

    # -- reports -----------------------------------------------------------------------

    def breach_type(self) -> int:
        """FENCE_STATUS.breach_type as ``GCS_MAVLINK::send_fence_status()`` translates it."""
        kind = FENCE_BREACH_NONE
        if self.breaches & FENCE_TYPE_ALT_MIN:
            kind = FENCE_BREACH_MINALT
        if self.breaches & FENCE_TYPE_ALT_MAX:
            kind = FENCE_BREACH_MAXALT
        if self.breaches & (FENCE_TYPE_CIRCLE | FENCE_TYPE_POLYGON):
            kind = FENCE_BREACH_BOUNDARY
        return kind

    def sys_status(self) -> tuple[bool, bool, bool]:
        """SYS_STATUS geofence bit (present, enabled, healthy): ``AC_Fence::sys_status_*``."""
        present = bool(self.present())
        enabled = present and self.action != 0 and bool(self.enabled())
        return present, enabled, not (present and self.breaches)
