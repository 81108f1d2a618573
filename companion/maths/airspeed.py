"""Ground speed <-> airspeed: the planner's model (1) speaks ground speed, ArduPlane takes
airspeed (it DENIES a ground-speed GUIDED_CHANGE_SPEED)."""

from __future__ import annotations

import math

from companion.maths.models import clamp
from companion.types import UAVState, VehicleLimits

__all__ = ["airspeed_for_groundspeed", "airspeed_setpoint"]


def airspeed_for_groundspeed(
    ground_speed: float, course: float, wind_north: float = 0.0, wind_east: float = 0.0
) -> float:
    """Airspeed that gives ``ground_speed`` along ``course`` in the wind (the velocity the
    wind blows towards, m/s): |v_ground - v_wind|."""
    gn = ground_speed * math.cos(course) - wind_north
    ge = ground_speed * math.sin(course) - wind_east
    return math.hypot(gn, ge)


def airspeed_setpoint(
    uav: UAVState, accel: float, limits: VehicleLimits, period: float,
    wind: tuple[float, float] = (0.0, 0.0),
) -> float:
    """The airspeed to command for a decision's acceleration ``accel``.

    The ground speed ``clamp(v + a T)`` of model (1), converted to airspeed with the
    wind estimate (n, e), and kept within the speed limits: ArduPlane refuses
    airspeeds outside AIRSPEED_MIN..MAX, and a wild wind report must not produce one.
    """
    v_target = clamp(uav.speed + accel * period, limits.speed_min, limits.speed_max)
    airspeed = airspeed_for_groundspeed(v_target, uav.course, *wind)
    return clamp(airspeed, limits.speed_min, limits.speed_max)
