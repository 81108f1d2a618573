"""What the simulated ArduPlane reports about itself: the message builders of the endpoint.

Field dicts for SYS_STATUS, GPS_RAW_INT, HOME_POSITION, AUTOPILOT_VERSION, FENCE_STATUS,
WIND, NAV_CONTROLLER_OUTPUT and POSITION_TARGET_GLOBAL_INT from the world's truth and
the mode machine's state (encoders in :mod:`companion.mavlink.messages` where the
companion shares them). :func:`world_wind` is the one place the air's motion comes from.
"""

from __future__ import annotations

import math
from typing import Any

from companion.mavlink import constants as mc
from companion.mavlink import messages as wire
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.world.world import World

#: Version reported in AUTOPILOT_VERSION: 4.5.0 "official" (FIRMWARE_VERSION_TYPE 255).
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | 255
CAPABILITIES = (
    mc.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mc.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mc.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mc.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mc.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mc.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
)
_SENSORS = (
    mc.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mc.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | mc.MAV_SYS_STATUS_SENSOR_GPS
    | mc.MAV_SYS_STATUS_AHRS
)


def world_wind(world: World) -> tuple[float, float, float]:
    """The air's velocity (m/s, NED, where it blows to) at the vehicle: the scenario's
    wind and gust (:class:`sim_autopilot.world.wind.WindField`; zero in calm air). WIND,
    VFR_HUD's airspeed and NAV_CONTROLLER_OUTPUT's airspeed error follow from it; the
    sim reports the true wind, where ArduPlane reports its EKF's estimate of it."""
    wn, we = world.wind.velocity
    return wn, we, 0.0


def airspeed(world: World) -> float:
    """True airspeed of the vehicle: |ground velocity - wind|."""
    uav = world.uav
    wn, we, _ = world_wind(world)
    return math.hypot(uav.speed * math.cos(uav.course) - wn, uav.speed * math.sin(uav.course) - we)


def wind_fields(world: World) -> dict[str, Any]:
    return wire.wind(*world_wind(world))


def sys_status(modes: GuidedModeMachine) -> dict[str, Any]:
    """SYS_STATUS; the geofence bit as ``AC_Fence::sys_status_present / _enabled / _failed``."""
    present, enabled, healthy = modes.fence.sys_status()
    fence_bit = mc.MAV_SYS_STATUS_GEOFENCE
    return {
        "onboard_control_sensors_present": _SENSORS | (fence_bit if present else 0),
        "onboard_control_sensors_enabled": _SENSORS | (fence_bit if enabled else 0),
        "onboard_control_sensors_health": _SENSORS | (fence_bit if healthy else 0),
        "load": 100,
        "voltage_battery": 12600,
        "current_battery": -1,
        "battery_remaining": -1,
        "drop_rate_comm": 0,
        "errors_comm": 0,
        "errors_count1": 0,
        "errors_count2": 0,
        "errors_count3": 0,
        "errors_count4": 0,
    }


def fence_status(modes: GuidedModeMachine) -> dict[str, Any] | None:
    """FENCE_STATUS, or None while the fence is disabled (``send_fence_status()`` sends
    nothing then)."""
    fence = modes.fence
    if not fence.enabled():
        return None
    return wire.fence_status(bool(fence.breaches), fence.breach_count, fence.breach_type(),
                             fence.breach_time_ms)


def gps_raw_int(world: World, now: float, altitude: float) -> dict[str, Any]:
    uav = world.reported_uav  # the GNSS fix, with the scenario's navigation error
    lat, lon, alt = world.scenario.origin.frame.to_geodetic(uav.north, uav.east, -altitude)
    return wire.gps_raw_int(now, lat, lon, alt, uav.speed, uav.course)


def home_position(world: World, now: float) -> dict[str, Any]:
    origin = world.scenario.origin
    return {
        "latitude": wire.deg_e7(origin.lat_deg),
        "longitude": wire.deg_e7(origin.lon_deg),
        "altitude": round(origin.alt_m * 1000.0),
        "x": 0.0,
        "y": 0.0,
        "z": 0.0,
        "q": [1.0, 0.0, 0.0, 0.0],
        "approach_x": 0.0,
        "approach_y": 0.0,
        "approach_z": 0.0,
        "time_usec": round(now * 1e6),
    }


def autopilot_version(system_id: int) -> dict[str, Any]:
    return {
        "capabilities": CAPABILITIES,
        "flight_sw_version": FLIGHT_SW_VERSION,
        "middleware_sw_version": 0,
        "os_sw_version": 0,
        "board_version": 0,
        "flight_custom_version": [0] * 8,
        "middleware_custom_version": [0] * 8,
        "os_custom_version": [0] * 8,
        "vendor_id": 0,
        "product_id": 0,
        "uid": system_id,
    }


def nav_controller_output(world: World, modes: GuidedModeMachine,
                          altitude: float) -> dict[str, Any] | None:
    """NAV_CONTROLLER_OUTPUT (``GCS_MAVLINK_Plane::send_nav_controller_output()``): bank
    demand, bearing and distance to ``next_WP_loc``, altitude error to the demanded
    altitude, cross-track error = distance off the loiter circle. None in MANUAL."""
    point = modes.loiter_point()
    if modes.mode == mc.PLANE_MODE_MANUAL or point is None:
        return None
    uav = world.uav
    dn, de = point.north - uav.north, point.east - uav.east
    dist = math.hypot(dn, de)
    demanded = modes.demanded_altitude
    alt_error = 0.0 if demanded is None else demanded - altitude
    target_airspeed, _ = modes.airspeed_demand()
    return wire.nav_controller_output(
        nav_roll=world.vehicle.bank_command, target_bearing=math.atan2(de, dn),
        wp_dist=dist, alt_error=alt_error, aspd_error=target_airspeed - airspeed(world),
        xtrack_error=dist - point.radius,
    )


def position_target(world: World, modes: GuidedModeMachine, time_boot_ms: int
                    ) -> dict[str, Any] | None:
    """POSITION_TARGET_GLOBAL_INT of ``next_WP_loc``, as
    ``GCS_MAVLINK_Plane::get_target_location()`` gives it."""
    wp = modes.waypoint
    if modes.mode == mc.PLANE_MODE_MANUAL or wp is None:
        return None
    frame = world.scenario.origin.frame
    lat, lon, alt = frame.to_geodetic(wp.north, wp.east, -wp.altitude)
    return wire.position_target_global_int(time_boot_ms, lat, lon, alt)
