"""ArduPlane's own lateral navigation, simplified: loiter about a point, and the stall cap.

Navigation works on the ground track, as ArduPlane's does: ``AP_L1_Control`` steers the
ground velocity (``_ahrs.groundspeed_vector()``) and scales its demand by the ground
speed, so in wind the aircraft crabs and the circle stays a circle over the ground.

* :func:`loiter_bank` plays ``Plane::update_loiter()`` -> ``AP_L1_Control::update_loiter()``
  as GUIDED (once the 3 s forced roll lapses), LOITER and RTL fly it: the L1 capture
  law towards the point, then the PD circle law at the loiter radius in the loiter
  direction, clamped to the roll limit (so a radius the bank cap cannot hold is flown
  wider, as on the aircraft). ``set_guided_WP()`` turns cross-tracking off in GUIDED,
  so ArduPlane too flies straight at the point rather than along a track.
* :func:`load_factor_roll_limit` is ``Plane::update_load_factor()`` (STALL_PREVENTION):
  the bank is capped so that the load factor ``1/sqrt(cos(bank))`` stays below
  ``airspeed / AIRSPEED_MIN``, never below 25 deg, and 25 deg at or below AIRSPEED_MIN.

Pure functions of the vehicle state (local NED metres, course clockwise from north).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.guidance.backup import BackupModel, l1_loiter_accel
from companion.maths.exact_step import G

#: ArduPlane runs ``navigate()`` (and so ``update_loiter()``) at 10 Hz.
NAV_PERIOD_S = 0.1
#: NAVL1_PERIOD and NAVL1_DAMPING at ArduPlane's defaults.
L1_PERIOD_S, L1_DAMPING = BackupModel().l1_period_s, BackupModel().l1_damping
#: ``update_load_factor()``'s floor: 25 degrees of bank are always allowed.
STALL_MIN_BANK = math.radians(25.0)


@dataclass(frozen=True, slots=True)
class NavState:
    """What the autopilot knows of its vehicle: position, course, speeds, altitude."""

    north: float
    east: float
    course: float  # course over the ground, rad
    speed: float  # ground speed, m/s
    altitude: float = 0.0  # m above home
    airspeed: float | None = None  # None = no wind, the ground speed
    heading: float | None = None  # rad, the yaw; None = no wind, the course

    @property
    def air(self) -> float:
        return self.speed if self.airspeed is None else self.airspeed

    @property
    def yaw(self) -> float:
        return self.course if self.heading is None else self.heading


@dataclass(frozen=True, slots=True)
class Waypoint:
    """ArduPlane's ``next_WP_loc``: a point (NED m), altitude above home, loiter sense."""

    north: float
    east: float
    altitude: float
    ccw: bool = False


@dataclass(frozen=True, slots=True)
class LoiterPoint:
    """A point to fly to and circle: centre, radius (m), direction (+1 = clockwise)."""

    north: float
    east: float
    altitude: float  # m above home
    radius: float
    direction: int = 1

    def distance(self, state: NavState) -> float:
        return math.hypot(state.north - self.north, state.east - self.east)


def loiter_bank(state: NavState, point: LoiterPoint) -> float:
    """Bank demand (rad, unclamped) that flies to ``point`` and circles it:
    ``AP_L1_Control::update_loiter()`` at ArduPlane's NAVL1_PERIOD and NAVL1_DAMPING
    (:func:`companion.guidance.backup.l1_loiter_accel`, the law the companion's shield
    simulates), as ``Plane::calc_nav_roll()`` turns it into a bank: atan(a / g)."""
    radius = max(point.radius, 1.0)
    vn, ve = state.speed * math.cos(state.course), state.speed * math.sin(state.course)
    direction = 1 if point.direction >= 0 else -1
    acc, _, _ = l1_loiter_accel(state.north - point.north, state.east - point.east, vn, ve,
                             radius, direction, L1_PERIOD_S, L1_DAMPING)
    return math.atan(acc / G)


def load_factor_roll_limit(airspeed: float, airspeed_min: float, roll_limit: float) -> float:
    """``update_load_factor()``'s bank limit at ``airspeed`` (rad, at most ``roll_limit``)."""
    max_load_factor = airspeed / max(airspeed_min, 1.0)
    if max_load_factor <= 1.0:
        return min(roll_limit, STALL_MIN_BANK)
    cap = max(math.acos(min(1.0, (1.0 / max_load_factor) ** 2)), STALL_MIN_BANK)
    return min(roll_limit, cap)
