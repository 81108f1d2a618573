"""Every MAVLink field encoder and decoder: wire values <-> the model's types and units.

Pure functions of field dicts and numbers (no pymavlink), in both directions:

* decoders of what the companion receives (GLOBAL_POSITION_INT, RADAR_TARGET_MEASUREMENT,
  NO_FLY_ZONE, ADSB_VEHICLE, fence items, WIND, FOLLOW_TARGET). Each raises
  :class:`ValueError` with a short reason for input it must reject (the caller counts
  the reason and carries on);
* encoders of what the companion sends (SET_ATTITUDE_TARGET, GUIDED_CHANGE_SPEED,
  FOLLOW_TARGET) and of the simulated vehicle's world truth (GLOBAL_POSITION_INT,
  ATTITUDE, VFR_HUD, the radar and zone reports).

Integers come out as the wire carries them (degE7, mm, cm/s, cdeg) and floats rounded
to float32 (:func:`f32`), so an in-process run, which skips the wire, sees exactly the
numbers a MAVLink run delivers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from companion.frames import LocalFrame
from companion.maths.angles import wrap_pi
from companion.maths.exact_step import G
from companion.mavlink import constants as mc
from companion.types import RadarMeasurement, TargetEstimate, UAVState, Zone

MAX_ABS_NED_M = 200_000.0  # farther than this from the origin is not a plausible zone
#: A radar std beyond these carries no information (and a bearing variance of a few
#: hundred rad^2 overflows the converted-measurement debiasing, exp(var/2)).
MAX_RANGE_STD_M = 100_000.0
MAX_BEARING_STD_RAD = 1.0
#: Ids of zones that do not come from NO_FLY_ZONE (whose ids are uint16) stay apart.
ADSB_ZONE_BASE = 1 << 24
FENCE_ZONE_BASE = 1 << 26
#: RADAR_TARGET_MEASUREMENT.flags: bit 0 the measurement is valid; bit 1 the range is
#: horizontal (the paper's planar model), clear: the slant range a real radar measures.
RADAR_FLAG_VALID = 1
RADAR_FLAG_PLANAR = 2
ADSB_FLAGS_VALID_COORDS = 1
ADSB_FLAGS_VALID_HEADING = 4
ADSB_FLAGS_VALID_VELOCITY = 8


# ----------------------------------------------------------------------------------
# Helpers
# ----------------------------------------------------------------------------------


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def f32(x: float) -> float:
    """``x`` as the wire carries it (MAVLink float fields are IEEE float32)."""
    return float(np.float32(x))


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


# ----------------------------------------------------------------------------------
# Wire -> model (what the companion receives)
# ----------------------------------------------------------------------------------


def uav_state_from_global_position(
    fields: Mapping[str, Any], frame: LocalFrame, speed_floor: float = 1.0
) -> tuple[float, UAVState, float]:
    """(time_s, state, altitude_m) from GLOBAL_POSITION_INT.

    Ground speed and course come from the NED velocity (vx, vy in cm/s): course is
    the direction of the ground velocity, not yaw (docs/conventions.md, Frames and units). Below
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
    (0 = unknown: the configured radar model applies). ``flags`` bit 0: valid; bit 1
    (``RADAR_FLAG_PLANAR``): the range is horizontal, else it is the slant range.
    """
    flags = int(fields.get("flags", 0))
    if not flags & RADAR_FLAG_VALID:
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
        slant=not flags & RADAR_FLAG_PLANAR,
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
    n, e = fence_item_ned(fields, frame)
    return Zone(FENCE_ZONE_BASE + int(fields["seq"]), n, e, radius, radius + buffer_m)


def fence_item_ned(fields: Mapping[str, Any], frame: LocalFrame) -> tuple[float, float]:
    """(north, east) of a fence item's point (MISSION_ITEM_INT x, y in degE7); raises
    ValueError ``fence_bad_position`` or ``fence_too_far``."""
    lat = int(fields["x"]) * 1e-7
    lon = int(fields["y"]) * 1e-7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError("fence_bad_position")
    n, e, _ = frame.to_ned(lat, lon)
    if abs(n) > MAX_ABS_NED_M or abs(e) > MAX_ABS_NED_M:
        raise ValueError("fence_too_far")
    return n, e


def wind_vector(direction_deg: float, speed: float) -> tuple[float, float]:
    """MAVLink WIND (direction the wind comes FROM, deg) -> velocity it blows towards (n, e)."""
    to = math.radians(direction_deg) + math.pi
    return speed * math.cos(to), speed * math.sin(to)


def follow_target_position(
    fields: Mapping[str, Any], frame: LocalFrame
) -> tuple[float, float, float]:
    """(time_s, north, east) of a FOLLOW_TARGET estimate."""
    n, e, _ = frame.to_ned(fields["lat"] * 1e-7, fields["lon"] * 1e-7)
    return fields["timestamp"] * 1e-3, n, e


def quaternion_bank(q: list[float]) -> float:
    """Roll angle of quaternion [w, x, y, z] (ZYX Euler)."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


# ----------------------------------------------------------------------------------
# Model -> wire (what the companion sends)
# ----------------------------------------------------------------------------------


def bank_quaternion(bank: float) -> list[float]:
    """Attitude quaternion [w, x, y, z] of a pure roll ``bank`` (pitch, yaw 0)."""
    return [math.cos(bank / 2.0), math.sin(bank / 2.0), 0.0, 0.0]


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


# ----------------------------------------------------------------------------------
# World truth -> wire (the simulated vehicle's reports)
# ----------------------------------------------------------------------------------


def global_position_int(
    state: UAVState, frame: LocalFrame, time_boot_ms: int, altitude_m: float
) -> dict[str, Any]:
    """GLOBAL_POSITION_INT of the UAV at ``altitude_m`` above the origin (level flight)."""
    lat, lon, alt = frame.to_geodetic(state.north, state.east, -altitude_m)
    hdg = math.degrees(state.course) % 360.0
    return {
        "time_boot_ms": int(time_boot_ms),
        "lat": round(lat * 1e7),
        "lon": round(lon * 1e7),
        "alt": round(alt * 1000.0),
        "relative_alt": round(altitude_m * 1000.0),
        "vx": _i16(state.speed * math.cos(state.course) * 100.0),
        "vy": _i16(state.speed * math.sin(state.course) * 100.0),
        "vz": 0,
        "hdg": round(hdg * 100.0) % 36000,
    }


def attitude(state: UAVState, bank: float, time_boot_ms: int, *,
             heading: float | None = None, airspeed: float | None = None) -> dict[str, Any]:
    """ATTITUDE: roll = bank, level pitch, yaw = the heading (None: the course, as in calm
    air) turning at the coordinated rate g tan(bank) / airspeed (None: the ground speed)."""
    v = state.speed if airspeed is None else airspeed
    return {
        "time_boot_ms": int(time_boot_ms),
        "roll": f32(bank),
        "pitch": 0.0,
        "yaw": f32(state.course if heading is None else heading),
        "rollspeed": 0.0,
        "pitchspeed": 0.0,
        "yawspeed": f32(G * math.tan(bank) / max(v, 1e-3)),
    }


def vfr_hud(
    state: UAVState, airspeed: float, altitude_m: float, throttle: int = 50
) -> dict[str, Any]:
    """VFR_HUD: airspeed and ground speed (m/s), heading (deg), throttle (%), altitude."""
    return {
        "airspeed": f32(airspeed),
        "groundspeed": f32(state.speed),
        "heading": round(math.degrees(state.course)) % 360,
        "throttle": throttle,
        "alt": f32(altitude_m),
        "climb": 0.0,
    }


def radar_target_measurement(m: RadarMeasurement, valid: bool = True) -> dict[str, Any]:
    """RADAR_TARGET_MEASUREMENT (private dialect, id 53000); a planar measurement sets
    ``RADAR_FLAG_PLANAR`` (the measurement's ``height`` stays on this side)."""
    flags = (RADAR_FLAG_VALID if valid else 0) | (0 if m.slant else RADAR_FLAG_PLANAR)
    return {
        "time_usec": round(m.time * 1e6),
        "target_id": m.target_id,
        "range": f32(m.range),
        "bearing": f32(m.bearing),
        "range_std": f32(m.range_std),
        "bearing_std": f32(m.bearing_std),
        "flags": flags,
    }


def no_fly_zone(zone: Zone, frame: LocalFrame, time_s: float) -> dict[str, Any]:
    """NO_FLY_ZONE (private dialect, id 53001) with the zone's centre at ``time_s``."""
    c = zone.centre_at(time_s)
    lat, lon, _ = frame.to_geodetic(float(c[0]), float(c[1]))
    return {
        "time_usec": round(time_s * 1e6),
        "zone_id": zone.zone_id,
        "lat": round(lat * 1e7),
        "lon": round(lon * 1e7),
        "radius_nofly": f32(zone.r_nofly),
        "radius_danger": f32(zone.r_danger),
        "vel_north": f32(zone.vel_north),
        "vel_east": f32(zone.vel_east),
        "flags": 1,
        "minor_ratio": f32(zone.minor_ratio if zone.minor_ratio < 1.0 else 0.0),
        "orientation": f32(zone.orientation),
    }


# ----------------------------------------------------------------------------------
# ArduPlane reports and GUIDED position commands (the sim's ArduPlane; DO_REPOSITION)
# ----------------------------------------------------------------------------------


def fence_status(breached: bool, breach_count: int, breach_type: int,
                 breach_time_ms: int) -> dict[str, Any]:
    """FENCE_STATUS as ``GCS_MAVLINK::send_fence_status()`` fills it (Plane: mitigation
    FENCE_MITIGATE_UNKNOWN = 0)."""
    return {
        "breach_status": 1 if breached else 0,
        "breach_count": min(int(breach_count), 65535),
        "breach_type": int(breach_type),
        "breach_time": int(breach_time_ms) & 0xFFFFFFFF,
        "breach_mitigation": 0,
    }


def wind(vel_north: float, vel_east: float, vel_down: float = 0.0) -> dict[str, Any]:
    """WIND (ardupilotmega.xml) of the air's velocity (m/s, NED, where it blows to), as
    ``GCS_MAVLINK_Plane::send_wind()``: the direction it comes FROM (deg), horizontal speed."""
    return {
        "direction": f32(math.degrees(math.atan2(-vel_east, -vel_north))),
        "speed": f32(math.hypot(vel_north, vel_east)),
        "speed_z": f32(vel_down),
    }


def nav_controller_output(
    nav_roll: float, target_bearing: float, wp_dist: float, alt_error: float,
    aspd_error: float, xtrack_error: float, nav_bearing: float | None = None,
) -> dict[str, Any]:
    """NAV_CONTROLLER_OUTPUT (angles in rad in, degrees out; ArduPlane sends the airspeed
    error x100, "incorrect units", and so does this)."""
    nb = target_bearing if nav_bearing is None else nav_bearing
    return {
        "nav_roll": f32(math.degrees(nav_roll)),
        "nav_pitch": 0.0,
        "nav_bearing": _i16(math.degrees(wrap_pi(nb))),
        "target_bearing": _i16(math.degrees(wrap_pi(target_bearing))),
        "wp_dist": int(min(max(wp_dist, 0.0), 65535.0)),
        "alt_error": f32(alt_error),
        "aspd_error": f32(aspd_error * 100.0),
        "xtrack_error": f32(xtrack_error),
    }


def position_target_global_int(time_boot_ms: int, lat_deg: float, lon_deg: float,
                               alt_amsl_m: float) -> dict[str, Any]:
    """POSITION_TARGET_GLOBAL_INT of a target location (``next_WP_loc``), position only."""
    return {
        "time_boot_ms": int(time_boot_ms),
        "coordinate_frame": mc.MAV_FRAME_GLOBAL_INT,
        "type_mask": 0xFFF8,  # velocities, accelerations, yaw and yaw rate ignored
        "lat_int": round(lat_deg * 1e7),
        "lon_int": round(lon_deg * 1e7),
        "alt": f32(alt_amsl_m),
        "vx": 0.0, "vy": 0.0, "vz": 0.0,
        "afx": 0.0, "afy": 0.0, "afz": 0.0,
        "yaw": 0.0, "yaw_rate": 0.0,
    }


def do_reposition_fields(
    frame: LocalFrame, north: float, east: float, alt_amsl_m: float, *,
    radius: float = 0.0, ccw: bool = False, change_mode: bool = False,
) -> dict[str, Any]:
    """COMMAND_INT fields (less targets) of MAV_CMD_DO_REPOSITION to a local point:
    param2 bit 0 = change mode to GUIDED, param3 = loiter radius (> 0 to set one),
    param4 = non-zero for counter-clockwise (ArduPlane's reading), altitude AMSL."""
    lat, lon, _ = frame.to_geodetic(north, east)
    return {
        "frame": mc.MAV_FRAME_GLOBAL_INT,
        "command": mc.MAV_CMD_DO_REPOSITION,
        "current": 0,
        "autocontinue": 0,
        "param1": -1.0,  # ground speed: no change
        "param2": 1.0 if change_mode else 0.0,
        "param3": f32(radius),
        "param4": 1.0 if ccw else 0.0,
        "x": round(lat * 1e7),
        "y": round(lon * 1e7),
        "z": f32(alt_amsl_m),
    }


# ----------------------------------------------------------------------------------
# The sim's ArduPlane: GNSS fix, home and fence items (degE7 both ways)
# ----------------------------------------------------------------------------------


def deg_e7(deg: float) -> int:
    """Degrees as the wire's degE7 integer (lat/lon of positions and mission items)."""
    return round(deg * 1e7)


def from_deg_e7(value: float) -> float:
    """A degE7 integer as degrees."""
    return value * 1e-7


def gps_raw_int(time_s: float, lat: float, lon: float, alt: float, speed: float,
                course: float) -> dict[str, Any]:
    """GPS_RAW_INT of a 3-D fix at geodetic (lat, lon, alt AMSL), ground speed (m/s) and
    course (rad): a fixed HDOP/VDOP and satellite count."""
    return {
        "time_usec": round(time_s * 1e6), "fix_type": mc.GPS_FIX_TYPE_3D_FIX,
        "lat": deg_e7(lat), "lon": deg_e7(lon), "alt": round(alt * 1000.0),
        "eph": 100, "epv": 150, "vel": min(65534, round(speed * 100.0)),
        "cog": round(math.degrees(course) % 360.0 * 100.0) % 36000, "satellites_visible": 12,
    }
