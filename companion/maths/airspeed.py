"""Ground speed <-> airspeed: ArduPlane takes airspeed (it DENIES a ground-speed
GUIDED_CHANGE_SPEED). The planner plans in air-relative terms when it has a wind
estimate (its acceleration is then the airspeed's); without one air and ground agree."""

from __future__ import annotations

import math

from companion.maths.models import air_relative, clamp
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

    The planner's speed ``clamp(v + a T)``, with ``v`` the airspeed of the ground state
    ``uav`` in the wind estimate (n, e) (the planner plans air-relative kinematics plus
    the wind's drift, so ``a`` is the airspeed's rate), kept within the speed limits:
    ArduPlane refuses airspeeds outside AIRSPEED_MIN..MAX, and a wild wind report must
    not produce one. In zero wind it is the ground speed of model (1).
    """
    air = air_relative(uav, wind) if all(map(math.isfinite, wind)) else uav
    v_target = clamp(air.speed + accel * period, limits.speed_min, limits.speed_max)
    airspeed = airspeed_for_groundspeed(v_target, air.course)
    return clamp(airspeed, limits.speed_min, limits.speed_max)
