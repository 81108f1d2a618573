"""Encoding world truth into MAVLink field values, and decoding the companion's commands.

Pure functions of numbers (no pymavlink). Integers are produced as the wire carries
them (degE7, mm, cm/s, cdeg) and floats rounded to float32, so the in-process
campaign, which skips the wire, sees exactly the values a MAVLink run delivers.
"""

from __future__ import annotations

import math
from typing import Any

from companion.frames import LocalFrame
from companion.telemetry import f32
from companion.types import RadarMeasurement, UAVState, Zone


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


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


def attitude(state: UAVState, bank: float, time_boot_ms: int) -> dict[str, Any]:
    """ATTITUDE: roll = bank, level pitch, yaw = course (no wind: yaw equals course)."""
    return {
        "time_boot_ms": int(time_boot_ms),
        "roll": f32(bank),
        "pitch": 0.0,
        "yaw": f32(state.course),
        "rollspeed": 0.0,
        "pitchspeed": 0.0,
        "yawspeed": f32(9.80665 * math.tan(bank) / max(state.speed, 1e-3)),
    }


def vfr_hud(
    state: UAVState, airspeed: float, altitude_m: float, throttle: int = 50
) -> dict[str, Any]:
    return {
        "airspeed": f32(airspeed),
        "groundspeed": f32(state.speed),
        "heading": round(math.degrees(state.course)) % 360,
        "throttle": throttle,
        "alt": f32(altitude_m),
        "climb": 0.0,
    }


def radar_target_measurement(m: RadarMeasurement, valid: bool = True) -> dict[str, Any]:
    """RADAR_TARGET_MEASUREMENT (private dialect, id 53000)."""
    return {
        "time_usec": round(m.time * 1e6),
        "target_id": m.target_id,
        "range": f32(m.range),
        "bearing": f32(m.bearing),
        "range_std": f32(m.range_std),
        "bearing_std": f32(m.bearing_std),
        "flags": 1 if valid else 0,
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

