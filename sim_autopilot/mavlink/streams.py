"""Telemetry streams of the simulated ArduPlane: which messages, how often.

* :data:`ARDUPILOT_STREAMABLE` is the id table of ``GCS_MAVLINK::mavlink_id_to_ap_message_id()``
  (``libraries/GCS_MAVLink/GCS_Common.cpp``): SET_MESSAGE_INTERVAL for an id outside it
  gets MAV_RESULT_FAILED and the STATUSTEXT :func:`no_ap_message_text`, as
  ``set_mavlink_message_id_interval()`` sends. An id inside it is ACCEPTED; the sim
  streams those it can produce (:data:`STREAM_NAMES`) and, having no such sensor, sends
  nothing for the rest (RAW_IMU, VIBRATION ...), where ArduPlane would.
* ``GCS_MAVLINK::set_message_interval()``: interval 0 = back to the default, -1 = stop,
  below 1 ms = 1 ms, above 60 s = 60 s.
* :data:`DATA_STREAM_GROUPS`: REQUEST_DATA_STREAM's groups as ArduPlane's stream tables
  list them (``ArduPlane/GCS_Mavlink.cpp`` ``STREAM_*_msgs``), restricted to what the sim
  produces: FENCE_STATUS, NAV_CONTROLLER_OUTPUT and POSITION_TARGET_GLOBAL_INT are in
  EXTENDED_STATUS, WIND in EXTRA3.
"""

from __future__ import annotations

from companion.mavlink import constants as mc

MSG_ID_NAV_CONTROLLER_OUTPUT = 62
MSG_ID_POSITION_TARGET_GLOBAL_INT = 87

#: Default stream intervals (s, autopilot time); what ArduPilot SITL streams at 4 Hz / 1 Hz.
DEFAULT_INTERVALS: dict[int, float] = {
    mc.MSG_ID_GLOBAL_POSITION_INT: 0.25,
    mc.MSG_ID_ATTITUDE: 0.25,
    mc.MSG_ID_VFR_HUD: 0.25,
    mc.MSG_ID_SYS_STATUS: 1.0,
    mc.MSG_ID_GPS_RAW_INT: 1.0,
}
#: Messages the sim can stream or send on request, by id.
STREAM_NAMES: dict[int, str] = {
    mc.MSG_ID_HEARTBEAT: "HEARTBEAT",
    mc.MSG_ID_SYS_STATUS: "SYS_STATUS",
    mc.MSG_ID_GPS_RAW_INT: "GPS_RAW_INT",
    mc.MSG_ID_ATTITUDE: "ATTITUDE",
    mc.MSG_ID_GLOBAL_POSITION_INT: "GLOBAL_POSITION_INT",
    MSG_ID_NAV_CONTROLLER_OUTPUT: "NAV_CONTROLLER_OUTPUT",
    mc.MSG_ID_VFR_HUD: "VFR_HUD",
    MSG_ID_POSITION_TARGET_GLOBAL_INT: "POSITION_TARGET_GLOBAL_INT",
    mc.MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION",
    mc.MSG_ID_FENCE_STATUS: "FENCE_STATUS",
    mc.MSG_ID_WIND: "WIND",
    mc.MSG_ID_HOME_POSITION: "HOME_POSITION",
}
#: Every MAVLink id ``mavlink_id_to_ap_message_id()`` maps (its build-dependent entries
#: included): HEARTBEAT, ATTITUDE, ATTITUDE_QUATERNION, GLOBAL_POSITION_INT, HOME_POSITION,
#: GPS_GLOBAL_ORIGIN, SYS_STATUS, POWER_STATUS, MCU_STATUS, MEMINFO, NAV_CONTROLLER_OUTPUT,
#: MISSION_CURRENT, VFR_HUD, SERVO_OUTPUT_RAW, RC_CHANNELS, RC_CHANNELS_RAW, RAW_IMU,
#: SCALED_IMU(2, 3), SCALED_PRESSURE(2, 3), GPS_RAW_INT, GPS_RTK, GPS2_RAW, GPS2_RTK,
#: SYSTEM_TIME, RC_CHANNELS_SCALED, PARAM_VALUE, FENCE_STATUS, AHRS, SIMSTATE, SIM_STATE,
#: AHRS2, HWSTATUS, WIND, RANGEFINDER, DISTANCE_SENSOR, TERRAIN_REQUEST, BATTERY2,
#: CAMERA_FEEDBACK, GIMBAL_DEVICE_ATTITUDE_STATUS, AUTOPILOT_STATE_FOR_GIMBAL_DEVICE,
#: OPTICAL_FLOW, MAG_CAL_PROGRESS, MAG_CAL_REPORT, EKF_STATUS_REPORT, LOCAL_POSITION_NED,
#: PID_TUNING, VIBRATION, RPM, MISSION_ITEM_REACHED, ATTITUDE_TARGET,
#: POSITION_TARGET_GLOBAL_INT, POSITION_TARGET_LOCAL_NED, ADSB_VEHICLE, BATTERY_STATUS,
#: AOA_SSA, DEEPSTALL, EXTENDED_SYS_STATE, AUTOPILOT_VERSION, EFI_STATUS,
#: GENERATOR_STATUS, WINCH_STATUS, ESC_TELEMETRY_1_TO_4, HIGH_LATENCY2, AIS_VESSEL,
#: UAVIONIX_ADSB_OUT_STATUS.
ARDUPILOT_STREAMABLE: frozenset[int] = frozenset({
    0, 30, 31, 33, 242, 49, 1, 125, 11039, 152, 62, 42, 74, 36, 65, 35, 27, 26, 116, 129,
    29, 137, 143, 24, 127, 124, 128, 2, 34, 22, 162, 163, 164, 108, 178, 165, 168, 173,
    132, 133, 181, 180, 285, 286, 100, 191, 192, 193, 32, 194, 241, 226, 46, 83, 87, 85,
    246, 147, 11020, 195, 245, 148, 225, 373, 9005, 11030, 235, 301, 10008,
})
#: REQUEST_DATA_STREAM groups (ArduPlane's STREAM_*_msgs), what the sim produces of them.
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mc.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mc.MSG_ID_SYS_STATUS, mc.MSG_ID_GPS_RAW_INT, MSG_ID_NAV_CONTROLLER_OUTPUT,
        mc.MSG_ID_FENCE_STATUS, MSG_ID_POSITION_TARGET_GLOBAL_INT),
    mc.MAV_DATA_STREAM_POSITION: (mc.MSG_ID_GLOBAL_POSITION_INT,),
    mc.MAV_DATA_STREAM_EXTRA1: (mc.MSG_ID_ATTITUDE,),
    mc.MAV_DATA_STREAM_EXTRA2: (mc.MSG_ID_VFR_HUD,),
    mc.MAV_DATA_STREAM_EXTRA3: (mc.MSG_ID_WIND,),
}


def no_ap_message_text(msg_id: int) -> str:
    """The STATUSTEXT (severity INFO) of ``GCS_MAVLINK::set_mavlink_message_id_interval()``."""
    return f"No ap_message for mavlink id ({msg_id})"


class StreamScheduler:
    """Per-message intervals in autopilot time; tells which streams are due."""

    def __init__(self, intervals: dict[int, float] | None = None) -> None:
        chosen = DEFAULT_INTERVALS if intervals is None else intervals
        self.intervals: dict[int, float] = dict(chosen)
        self._next: dict[int, float] = {}

    def set_interval(self, msg_id: int, interval: float | None) -> None:
        """Stream ``msg_id`` every ``interval`` s; None or <= 0 stops it."""
        if interval is None or interval <= 0.0:
            self.intervals.pop(msg_id, None)
            self._next.pop(msg_id, None)
        else:
            self.intervals[msg_id] = interval
            self._next.pop(msg_id, None)  # restart the phase: first one goes out now

    def reset(self, msg_id: int) -> None:
        """Back to the default interval (or off if it has none)."""
        self.set_interval(msg_id, DEFAULT_INTERVALS.get(msg_id))

    def set_interval_us(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: ``GCS_MAVLINK::set_message_interval()``'s result."""
        if msg_id not in ARDUPILOT_STREAMABLE:
            return mc.MAV_RESULT_FAILED
        us = int(interval_us)
        if us == 0:
            self.reset(msg_id)
        elif us == -1:
            self.set_interval(msg_id, None)
        else:
            self.set_interval(msg_id, min(max(us, 1000), 60_000_000) * 1e-6)
        return mc.MAV_RESULT_ACCEPTED

    def due(self, now: float) -> list[int]:
        """Ids due at ``now`` (each at most once per call), in a fixed order."""
        out = []
        for msg_id in sorted(self.intervals):
            period = self.intervals[msg_id]
            nxt = self._next.get(msg_id)
            if nxt is None or now + 1e-9 >= nxt:
                out.append(msg_id)
                # Keep the phase; after a stall restart it rather than send a burst.
                nxt = now + period if nxt is None or nxt + period <= now else nxt + period
                self._next[msg_id] = nxt
        return out
