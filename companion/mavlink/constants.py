"""MAVLink enum values the project uses, as plain ints (no pymavlink import).

Values are those of pymavlink's ``common.xml`` / ``standard.xml`` / ``minimal.xml``
(MAVLink 2, checked against pymavlink 2.4.50) unless marked otherwise; the ArduPlane
flight-mode numbers come from ArduPilot's ``ArduPlane/mode.h`` (``Mode::Number``), the
parameter names from ArduPlane's parameter documentation. Keeping them here lets the
service and the simulator speak MAVLink without touching pymavlink's global state.
"""

from __future__ import annotations

from typing import Final

# --- MAV_TYPE (minimal.xml) --------------------------------------------------------
MAV_TYPE_FIXED_WING: Final = 1
MAV_TYPE_GCS: Final = 6
MAV_TYPE_ONBOARD_CONTROLLER: Final = 18

# --- MAV_AUTOPILOT (minimal.xml) ---------------------------------------------------
MAV_AUTOPILOT_ARDUPILOTMEGA: Final = 3
MAV_AUTOPILOT_INVALID: Final = 8

# --- MAV_STATE (minimal.xml) -------------------------------------------------------
MAV_STATE_STANDBY: Final = 3
MAV_STATE_ACTIVE: Final = 4
MAV_STATE_CRITICAL: Final = 5

# --- MAV_MODE_FLAG (minimal.xml) ---------------------------------------------------
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: Final = 1
MAV_MODE_FLAG_GUIDED_ENABLED: Final = 8
MAV_MODE_FLAG_STABILIZE_ENABLED: Final = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED: Final = 64
MAV_MODE_FLAG_SAFETY_ARMED: Final = 128

# --- MAV_COMPONENT (minimal.xml) ---------------------------------------------------
MAV_COMP_ID_ALL: Final = 0
MAV_COMP_ID_AUTOPILOT1: Final = 1
MAV_COMP_ID_USER1: Final = 25
MAV_COMP_ID_USER2: Final = 26
MAV_COMP_ID_MISSIONPLANNER: Final = 190
MAV_COMP_ID_ONBOARD_COMPUTER: Final = 191
MAV_COMP_ID_OBSTACLE_AVOIDANCE: Final = 196

#: The simulated radar: a payload of our own with no standard component id, so the
#: first of the ids MAVLink reserves for private components (MAV_COMP_ID_USER1).
RADAR_COMPONENT_ID: Final = MAV_COMP_ID_USER1
#: The simulated obstacle / no-fly-zone sensor: MAV_COMP_ID_USER2, likewise private.
#: (MAV_COMP_ID_OBSTACLE_AVOIDANCE = 196 denotes an avoidance *planner*, not a sensor.)
OBSTACLE_SENSOR_COMPONENT_ID: Final = MAV_COMP_ID_USER2

# --- MAV_CMD (common.xml) ----------------------------------------------------------
MAV_CMD_NAV_LOITER_UNLIM: Final = 17
MAV_CMD_DO_SET_MODE: Final = 176
MAV_CMD_DO_CHANGE_SPEED: Final = 178
MAV_CMD_DO_SET_HOME: Final = 179
MAV_CMD_DO_REPOSITION: Final = 192
MAV_CMD_COMPONENT_ARM_DISARM: Final = 400
MAV_CMD_GET_HOME_POSITION: Final = 410
MAV_CMD_SET_MESSAGE_INTERVAL: Final = 511
MAV_CMD_REQUEST_MESSAGE: Final = 512
MAV_CMD_REQUEST_PROTOCOL_VERSION: Final = 519
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Final = 520
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: Final = 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: Final = 5004
MAV_CMD_GUIDED_CHANGE_SPEED: Final = 43000

# --- MAV_RESULT (common.xml) -------------------------------------------------------
MAV_RESULT_ACCEPTED: Final = 0
MAV_RESULT_TEMPORARILY_REJECTED: Final = 1
MAV_RESULT_DENIED: Final = 2
MAV_RESULT_UNSUPPORTED: Final = 3
MAV_RESULT_FAILED: Final = 4
MAV_RESULT_IN_PROGRESS: Final = 5

# --- MAV_MISSION_TYPE / MAV_MISSION_RESULT (common.xml) ----------------------------
MAV_MISSION_TYPE_MISSION: Final = 0
MAV_MISSION_TYPE_FENCE: Final = 1
MAV_MISSION_TYPE_RALLY: Final = 2
MAV_MISSION_TYPE_ALL: Final = 255
MAV_MISSION_ACCEPTED: Final = 0
MAV_MISSION_ERROR: Final = 1
MAV_MISSION_UNSUPPORTED: Final = 3
MAV_MISSION_INVALID_SEQUENCE: Final = 13
MAV_MISSION_DENIED: Final = 14

# --- MAV_FRAME (common.xml) --------------------------------------------------------
MAV_FRAME_GLOBAL: Final = 0
MAV_FRAME_LOCAL_NED: Final = 1
MAV_FRAME_MISSION: Final = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT: Final = 3
MAV_FRAME_GLOBAL_INT: Final = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: Final = 6

# --- MAV_SEVERITY (common.xml) -----------------------------------------------------
MAV_SEVERITY_CRITICAL: Final = 2
MAV_SEVERITY_ERROR: Final = 3
MAV_SEVERITY_WARNING: Final = 4
MAV_SEVERITY_NOTICE: Final = 5
MAV_SEVERITY_INFO: Final = 6
MAV_SEVERITY_DEBUG: Final = 7

# --- MAV_PARAM_TYPE (common.xml) ---------------------------------------------------
MAV_PARAM_TYPE_UINT8: Final = 1
MAV_PARAM_TYPE_INT32: Final = 6
MAV_PARAM_TYPE_REAL32: Final = 9

# --- MAV_DATA_STREAM (common.xml, deprecated but still used by MAVProxy) ------------
MAV_DATA_STREAM_ALL: Final = 0
MAV_DATA_STREAM_RAW_SENSORS: Final = 1
MAV_DATA_STREAM_EXTENDED_STATUS: Final = 2
MAV_DATA_STREAM_RC_CHANNELS: Final = 3
MAV_DATA_STREAM_RAW_CONTROLLER: Final = 4
MAV_DATA_STREAM_POSITION: Final = 6
MAV_DATA_STREAM_EXTRA1: Final = 10
MAV_DATA_STREAM_EXTRA2: Final = 11
MAV_DATA_STREAM_EXTRA3: Final = 12

# --- MAV_PROTOCOL_CAPABILITY (common.xml) ------------------------------------------
MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT: Final = 2
MAV_PROTOCOL_CAPABILITY_MISSION_INT: Final = 4
MAV_PROTOCOL_CAPABILITY_COMMAND_INT: Final = 8
MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET: Final = 64
MAV_PROTOCOL_CAPABILITY_MAVLINK2: Final = 8192
MAV_PROTOCOL_CAPABILITY_MISSION_FENCE: Final = 16384

# --- MAV_SYS_STATUS_SENSOR (common.xml) --------------------------------------------
MAV_SYS_STATUS_SENSOR_3D_GYRO: Final = 1
MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE: Final = 16
MAV_SYS_STATUS_SENSOR_GPS: Final = 32
MAV_SYS_STATUS_GEOFENCE: Final = 1048576
MAV_SYS_STATUS_AHRS: Final = 2097152

# --- GPS_FIX_TYPE (common.xml) -----------------------------------------------------
GPS_FIX_TYPE_3D_FIX: Final = 3

# --- SPEED_TYPE (common.xml) -------------------------------------------------------
SPEED_TYPE_AIRSPEED: Final = 0
SPEED_TYPE_GROUNDSPEED: Final = 1

# --- ATTITUDE_TARGET_TYPEMASK (common.xml) -----------------------------------------
ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE: Final = 1
ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE: Final = 2
ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE: Final = 4
ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE: Final = 64
ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE: Final = 128
#: The mask the companion sends (docs/mavlink.md, what the companion sends). ArduPlane
#: inverts the mask and reads "roll-rate bit clear" as "take roll from q", so 0xC6 forces
#: roll only; pitch and throttle stay with its own controllers (ArduPlane
#: GCS_Mavlink.cpp, ``handle_set_attitude_target``).
GUIDED_ROLL_ONLY_TYPE_MASK: Final = 0xC6

# --- ArduPlane flight modes (ArduPlane/mode.h, Mode::Number, 4.1 to 4.6) -------------
PLANE_MODE_MANUAL: Final = 0
PLANE_MODE_CIRCLE: Final = 1
PLANE_MODE_STABILIZE: Final = 2
PLANE_MODE_TRAINING: Final = 3
PLANE_MODE_ACRO: Final = 4
PLANE_MODE_FBWA: Final = 5
PLANE_MODE_FBWB: Final = 6
PLANE_MODE_CRUISE: Final = 7
PLANE_MODE_AUTOTUNE: Final = 8
PLANE_MODE_AUTO: Final = 10  # 9 is unused
PLANE_MODE_RTL: Final = 11
PLANE_MODE_LOITER: Final = 12
PLANE_MODE_TAKEOFF: Final = 13
PLANE_MODE_AVOID_ADSB: Final = 14
PLANE_MODE_GUIDED: Final = 15
PLANE_MODE_INITIALISING: Final = 16
PLANE_MODE_QSTABILIZE: Final = 17  # 17-23 and 25: QuadPlane builds only
PLANE_MODE_QHOVER: Final = 18
PLANE_MODE_QLOITER: Final = 19
PLANE_MODE_QLAND: Final = 20
PLANE_MODE_QRTL: Final = 21
PLANE_MODE_QAUTOTUNE: Final = 22
PLANE_MODE_QACRO: Final = 23
PLANE_MODE_THERMAL: Final = 24
PLANE_MODE_LOITER_ALT_QLAND: Final = 25

#: Mode names as MAVProxy / ArduPilot print them (``Mode::name()``; FBWA, FBWB short).
PLANE_MODE_NAMES: Final[dict[int, str]] = {
    PLANE_MODE_MANUAL: "MANUAL",
    PLANE_MODE_CIRCLE: "CIRCLE",
    PLANE_MODE_STABILIZE: "STABILIZE",
    PLANE_MODE_TRAINING: "TRAINING",
    PLANE_MODE_ACRO: "ACRO",
    PLANE_MODE_FBWA: "FBWA",
    PLANE_MODE_FBWB: "FBWB",
    PLANE_MODE_CRUISE: "CRUISE",
    PLANE_MODE_AUTOTUNE: "AUTOTUNE",
    PLANE_MODE_AUTO: "AUTO",
    PLANE_MODE_RTL: "RTL",
    PLANE_MODE_LOITER: "LOITER",
    PLANE_MODE_TAKEOFF: "TAKEOFF",
    PLANE_MODE_AVOID_ADSB: "AVOID_ADSB",
    PLANE_MODE_GUIDED: "GUIDED",
    PLANE_MODE_INITIALISING: "INITIALISING",
    PLANE_MODE_QSTABILIZE: "QSTABILIZE",
    PLANE_MODE_QHOVER: "QHOVER",
    PLANE_MODE_QLOITER: "QLOITER",
    PLANE_MODE_QLAND: "QLAND",
    PLANE_MODE_QRTL: "QRTL",
    PLANE_MODE_QAUTOTUNE: "QAUTOTUNE",
    PLANE_MODE_QACRO: "QACRO",
    PLANE_MODE_THERMAL: "THERMAL",
    PLANE_MODE_LOITER_ALT_QLAND: "LOITER_ALT_QLAND",
}

#: ArduPlane drops a forced roll (SET_ATTITUDE_TARGET) after this long without a new
#: setpoint (ArduPlane mode_guided.cpp: ``millis() - last_forced_rpy_ms.x < 3000``).
GUIDED_FORCED_ROLL_TIMEOUT_S: Final = 3.0

# --- Names shared by the companion and the simulator (this project's convention) ---
#: NAMED_VALUE_FLOAT name of the decision (policy) computation time, seconds.
NAMED_VALUE_DECISION_TIME: Final = "dec_time"
#: NAMED_VALUE_FLOAT name of the information gain of the chosen plan.
NAMED_VALUE_INFO_GAIN: Final = "info_gain"
#: NAMED_VALUE_FLOAT name sent last in a decision that commands no bank (value 1): the
#: decision of its ``time_boot_ms`` is made, and releases the autopilot (the shield found
#: no verified backup, or the companion may not command). A lockstep sim advances on it.
NAMED_VALUE_NO_COMMAND: Final = "no_cmd"
#: STATUSTEXT prefix the companion sends once at start: ``"policy=<name>"``.
STATUSTEXT_POLICY_PREFIX: Final = "policy="

# --- Message ids (common.xml / ardupilotmega.xml / guidance.xml) --------------------
MSG_ID_HEARTBEAT: Final = 0
MSG_ID_SYS_STATUS: Final = 1
MSG_ID_SET_MODE: Final = 11
MSG_ID_GPS_RAW_INT: Final = 24
MSG_ID_ATTITUDE: Final = 30
MSG_ID_GLOBAL_POSITION_INT: Final = 33
MSG_ID_VFR_HUD: Final = 74
MSG_ID_COMMAND_INT: Final = 75
MSG_ID_COMMAND_LONG: Final = 76
MSG_ID_SET_ATTITUDE_TARGET: Final = 82
MSG_ID_FOLLOW_TARGET: Final = 144
MSG_ID_AUTOPILOT_VERSION: Final = 148
MSG_ID_FENCE_STATUS: Final = 162
MSG_ID_WIND: Final = 168  # ardupilotmega.xml
MSG_ID_HOME_POSITION: Final = 242
MSG_ID_ADSB_VEHICLE: Final = 246
MSG_ID_STATUSTEXT: Final = 253
MSG_ID_RADAR_TARGET_MEASUREMENT: Final = 53000
MSG_ID_NO_FLY_ZONE: Final = 53001
MAV_CMD_GET_MESSAGE_INTERVAL: Final = 510
