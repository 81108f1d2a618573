"""Decoding MAVLink field values into model types, and encoding the companion's outputs.

Pure functions of field dicts (no pymavlink): the service applies them to received
messages and the in-process campaign applies them to the same wire values, so both
see identical numbers. Each decoder raises :class:`ValueError` with a short reason
for input it must reject (the caller counts the reason and carries on).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from companion.frames import LocalFrame
from companion.link import constants as mc
from companion.maths.angles import wrap_pi
from companion.maths.models import clamp
from companion.types import RadarMeasurement, TargetEstimate, UAVState, VehicleLimits, Zone

MAX_ABS_NED_M = 200_000.0  # farther than this from the origin is not a plausible zone
#: A radar std beyond these carries no information (and a bearing variance of a few
#: hundred rad^2 overflows the converted-measurement debiasing, exp(var/2)).
MAX_RANGE_STD_M = 100_000.0
MAX_BEARING_STD_RAD = 1.0
#: Ids of zones that do not come from NO_FLY_ZONE (whose ids are uint16) stay apart.
ADSB_ZONE_BASE = 1 << 24
FENCE_ZONE_BASE = 1 << 26
ADSB_FLAGS_VALID_COORDS = 1
ADSB_FLAGS_VALID_HEADING = 4
ADSB_FLAGS_VALID_VELOCITY = 8


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def uav_state_from_global_position(
    fields: Mapping[str, Any], frame: LocalFrame, speed_floor: float = 1.0
) -> tuple[float, UAVState, float]:
    """(time_s, state, altitude_m) from GLOBAL_POSITION_INT.

    Ground speed and course come from the NED velocity (vx, vy in cm/s): course is
    the direction of the ground velocity, not yaw (design section 2). Below
    ``speed_floor`` the course is undefined and the heading (hdg, cdeg) is used.
    """
    lat = fields["lat"] * 1e-7
    lon = fields["lon"] * 1e-7
    alt = fields["alt"] * 1e-3
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError("position out of range")
    n, e, _ = frame.to_ned(lat, lon, alt)
    vn = fields["vx"] * 0.01
    ve = fields["vy"] * 0.01
    speed = math.hypot(vn, ve)
    if speed >= speed_floor:
        course = math.atan2(ve, vn)
    else:
        hdg = fields.get("hdg", 65535)
        course = math.radians(hdg * 0.01) if hdg != 65535 else 0.0
    return fields["time_boot_ms"] * 1e-3, UAVState(n, e, speed, wrap_pi(course)), alt


def radar_from_fields(fields: Mapping[str, Any], time_offset_s: float = 0.0) -> RadarMeasurement:
    """RADAR_TARGET_MEASUREMENT -> measurement; rejects invalid flags and bad numbers.

    Accepted: range in [0, 1e6] m, bearing in (-pi, pi] (float32 rounding of pi
    allowed), stds in [0, ``MAX_RANGE_STD_M``] m and [0, ``MAX_BEARING_STD_RAD``] rad
    (0 = unknown: the configured radar model applies).
    """
    if not int(fields.get("flags", 0)) & 1:
        raise ValueError("radar_invalid_flag")
    r = float(fields["range"])
    b = float(fields["bearing"])
    rs = float(fields.get("range_std", 0.0))
    bs = float(fields.get("bearing_std", 0.0))
    if not _finite(r, b, rs, bs):
        raise ValueError("radar_not_finite")
    if r < 0.0 or r > 1e6:
        raise ValueError("radar_bad_range")
    if not (-math.pi < b <= math.pi + 1e-6):
        raise ValueError("radar_bad_bearing")
    if not (0.0 <= rs <= MAX_RANGE_STD_M and 0.0 <= bs <= MAX_BEARING_STD_RAD):
        raise ValueError("radar_bad_std")
    return RadarMeasurement(
        time=fields["time_usec"] * 1e-6 - time_offset_s,
        range=r,
        bearing=wrap_pi(b),
        range_std=rs,
        bearing_std=bs,
        target_id=int(fields.get("target_id", 0)),
    )


def zone_from_fields(fields: Mapping[str, Any], frame: LocalFrame) -> tuple[Zone, bool]:
    """NO_FLY_ZONE -> (zone, active). Rejects inconsistent radii and absurd positions."""
    lat = fields["lat"] * 1e-7
    lon = fields["lon"] * 1e-7
    r_nofly = float(fields["radius_nofly"])
    r_danger = float(fields["radius_danger"])
    vn = float(fields.get("vel_north", 0.0))
    ve = float(fields.get("vel_east", 0.0))
    ratio = float(fields.get("minor_ratio", 0.0) or 0.0)
    orient = float(fields.get("orientation", 0.0) or 0.0)
    if not _finite(r_nofly, r_danger, vn, ve, ratio, orient):
        raise ValueError("zone_not_finite")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError("zone_bad_position")
    if not (0.0 < r_nofly <= r_danger <= 50_000.0):
        raise ValueError("zone_bad_radii")
    if ratio < 0.0 or ratio > 1.0:
        raise ValueError("zone_bad_ratio")
    if math.hypot(vn, ve) > 500.0:
        raise ValueError("zone_bad_velocity")
    n, e, _ = frame.to_ned(lat, lon)
    if abs(n) > MAX_ABS_NED_M or abs(e) > MAX_ABS_NED_M:
        raise ValueError("zone_too_far")
    zone = Zone(
        zone_id=int(fields["zone_id"]),
        north=n,
        east=e,
        r_nofly=r_nofly,
        r_danger=r_danger,
        vel_north=vn,
        vel_east=ve,
        minor_ratio=1.0 if ratio in (0.0, 1.0) else ratio,
        orientation=orient,
        time=fields["time_usec"] * 1e-6,
    )
    return zone, bool(int(fields.get("flags", 1)) & 1)


def adsb_zone(fields: Mapping[str, Any], frame: LocalFrame, now: float,
              r_nofly: float, r_danger: float) -> Zone:
    """ADSB_VEHICLE -> a moving circular zone around the traffic (``now``: autopilot s).

    The zone's time is ``now - tslc`` (time since last contact); velocity from
    ``hor_velocity`` (cm/s) along ``heading`` (cdeg) when both are flagged valid.
    """
    flags = int(fields["flags"])
    if not flags & ADSB_FLAGS_VALID_COORDS:
        raise ValueError("adsb_no_coords")
    lat = int(fields["lat"]) * 1e-7
    lon = int(fields["lon"]) * 1e-7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError("adsb_bad_position")
    vn = ve = 0.0
    if flags & ADSB_FLAGS_VALID_VELOCITY and flags & ADSB_FLAGS_VALID_HEADING:
        speed = int(fields["hor_velocity"]) * 0.01
        hdg = math.radians(int(fields["heading"]) * 0.01)
        if speed > 500.0:
            raise ValueError("adsb_bad_velocity")
        vn, ve = speed * math.cos(hdg), speed * math.sin(hdg)
    n, e, _ = frame.to_ned(lat, lon)
    if abs(n) > MAX_ABS_NED_M or abs(e) > MAX_ABS_NED_M:
        raise ValueError("adsb_too_far")
    icao = int(fields["ICAO_address"]) & 0xFFFFFF
    seen = now - float(fields.get("tslc", 0))
    return Zone(ADSB_ZONE_BASE + icao, n, e, r_nofly, r_danger, vn, ve, time=seen)


def fence_zone(fields: Mapping[str, Any], frame: LocalFrame, buffer_m: float) -> Zone | None:
    """A fence MISSION_ITEM_INT -> a static zone, or None when it is not an exclusion circle.

    ``MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION``: param1 = radius (m), x/y = lat/lon degE7;
    the no-fly radius is the fence radius, the danger radius adds ``buffer_m``.
    """
    if int(fields["command"]) != mc.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION:
        return None
    radius = float(fields["param1"])
    if not (math.isfinite(radius) and 0.0 < radius <= 50_000.0):
        raise ValueError("fence_bad_radius")
    lat = int(fields["x"]) * 1e-7
    lon = int(fields["y"]) * 1e-7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError("fence_bad_position")
    n, e, _ = frame.to_ned(lat, lon)
    if abs(n) > MAX_ABS_NED_M or abs(e) > MAX_ABS_NED_M:
        raise ValueError("fence_too_far")
    return Zone(FENCE_ZONE_BASE + int(fields["seq"]), n, e, radius, radius + buffer_m)


def bank_quaternion(bank: float) -> list[float]:
    """Attitude quaternion [w, x, y, z] of a pure roll ``bank`` (pitch, yaw 0)."""
    return [math.cos(bank / 2.0), math.sin(bank / 2.0), 0.0, 0.0]


def quaternion_bank(q: list[float]) -> float:
    """Roll angle of quaternion [w, x, y, z] (ZYX Euler)."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


def airspeed_for_groundspeed(
    ground_speed: float, course: float, wind_north: float = 0.0, wind_east: float = 0.0
) -> float:
    """Airspeed that gives ``ground_speed`` along ``course`` in the wind (vector to where
    the wind blows, m/s): |v_ground - v_wind| (ArduPlane takes airspeed only)."""
    gn = ground_speed * math.cos(course) - wind_north
    ge = ground_speed * math.sin(course) - wind_east
    return math.hypot(gn, ge)


def airspeed_setpoint(
    uav: UAVState, accel: float, limits: VehicleLimits, period: float,
    wind: tuple[float, float] = (0.0, 0.0),
) -> float:
    """param2 of GUIDED_CHANGE_SPEED for a decision's acceleration ``accel``.

    The ground speed ``clamp(v + a T)`` of model (1), converted to airspeed with the
    wind estimate (n, e), and kept within the speed limits: ArduPlane refuses
    airspeeds outside AIRSPEED_MIN..MAX, and a wild wind report must not produce one.
    """
    v_target = clamp(uav.speed + accel * period, limits.speed_min, limits.speed_max)
    airspeed = airspeed_for_groundspeed(v_target, uav.course, *wind)
    return clamp(airspeed, limits.speed_min, limits.speed_max)


def wind_vector(direction_deg: float, speed: float) -> tuple[float, float]:
    """MAVLink WIND (direction the wind comes FROM, deg) -> velocity it blows towards (n, e)."""
    to = math.radians(direction_deg) + math.pi
    return speed * math.cos(to), speed * math.sin(to)


def follow_target_fields(
    estimate: TargetEstimate, frame: LocalFrame, time_boot_ms: int, alt_m: float
) -> dict[str, Any]:
    """FOLLOW_TARGET for a target estimate (a ground station shows it; Follow mode can use it)."""
    lat, lon, _ = frame.to_geodetic(float(estimate.mean[0]), float(estimate.mean[1]))
    cov = estimate.cov
    return {
        "timestamp": int(time_boot_ms),
        "est_capabilities": 0b011,  # position and velocity
        "lat": round(lat * 1e7),
        "lon": round(lon * 1e7),
        "alt": float(alt_m),
        "vel": [float(estimate.mean[2]), float(estimate.mean[3]), 0.0],
        "acc": [0.0, 0.0, 0.0],
        "attitude_q": [1.0, 0.0, 0.0, 0.0],
        "rates": [0.0, 0.0, 0.0],
        "position_cov": [float(cov[0, 0]), float(cov[1, 1]), 0.0],
        "custom_state": 0,
    }


def follow_target_position(
    fields: Mapping[str, Any], frame: LocalFrame
) -> tuple[float, float, float]:
    """(time_s, north, east) of a FOLLOW_TARGET estimate."""
    n, e, _ = frame.to_ned(fields["lat"] * 1e-7, fields["lon"] * 1e-7)
    return fields["timestamp"] * 1e-3, n, e


def f32(x: float) -> float:
    """``x`` as the wire carries it (MAVLink float fields are IEEE float32)."""
    return float(np.float32(x))


def attitude_target_fields(bank: float, time_boot_ms: int) -> dict[str, Any]:
    """SET_ATTITUDE_TARGET fields for a bank demand (type_mask 0xC6: roll from q only,
    pitch and throttle left to the autopilot's own controllers)."""
    return {
        "time_boot_ms": int(time_boot_ms),
        "type_mask": 0xC6,
        "q": [f32(v) for v in bank_quaternion(bank)],
        "body_roll_rate": 0.0,
        "body_pitch_rate": 0.0,
        "body_yaw_rate": 0.0,
        "thrust": 0.0,
    }


def change_speed_params(airspeed: float, rate: float) -> tuple[float, float, float]:
    """(param1, param2, param3) of MAV_CMD_GUIDED_CHANGE_SPEED: airspeed type, target, ramp."""
    return 0.0, f32(airspeed), f32(abs(rate))
