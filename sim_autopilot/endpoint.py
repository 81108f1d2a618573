"""The simulated ArduPlane's MAVLink endpoint over a :class:`~companion.mavlink.transports.Link`.

Speaks as the autopilot (component 1) of the vehicle's system, and as two further
components of the same system: the radar (``RADAR_TARGET_MEASUREMENT``) and the
obstacle sensor (``NO_FLY_ZONE``). It answers what real ground stations and the
companion ask of ArduPlane: heartbeat, telemetry streams honouring
``SET_MESSAGE_INTERVAL`` and ``REQUEST_DATA_STREAM``, ``COMMAND_ACK`` for every
command addressed to it, ``AUTOPILOT_VERSION`` / ``HOME_POSITION`` on request, the
parameter protocol, the mission protocol (fence exclusion circles; no mission or
rally items), and mode changes. GUIDED semantics live in :mod:`sim_autopilot.modes`.

The endpoint is driven by the runner: :meth:`SimEndpoint.handle` for each received
message, :meth:`SimEndpoint.poll_streams` / :meth:`SimEndpoint.send_heartbeat` on the
runner's schedule, and the ``publish_*`` methods for sensor data.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar

from companion.mavlink import constants as mav
from companion.mavlink import messages as wire
from companion.mavlink.messages import f32
from companion.mavlink.transports.base import Link, Message
from companion.types import RadarMeasurement, Zone
from sim_autopilot.modes import GuidedModeMachine
from sim_autopilot.world import World

log = logging.getLogger(__name__)

#: Default stream intervals (s, autopilot time); what ArduPilot SITL streams at 4 Hz / 1 Hz.
DEFAULT_INTERVALS: dict[int, float] = {
    mav.MSG_ID_GLOBAL_POSITION_INT: 0.25,
    mav.MSG_ID_ATTITUDE: 0.25,
    mav.MSG_ID_VFR_HUD: 0.25,
    mav.MSG_ID_SYS_STATUS: 1.0,
    mav.MSG_ID_GPS_RAW_INT: 1.0,
}
#: Messages that can be streamed or requested, by id.
STREAM_NAMES: dict[int, str] = {
    mav.MSG_ID_GLOBAL_POSITION_INT: "GLOBAL_POSITION_INT",
    mav.MSG_ID_ATTITUDE: "ATTITUDE",
    mav.MSG_ID_VFR_HUD: "VFR_HUD",
    mav.MSG_ID_SYS_STATUS: "SYS_STATUS",
    mav.MSG_ID_GPS_RAW_INT: "GPS_RAW_INT",
    mav.MSG_ID_HOME_POSITION: "HOME_POSITION",
}
#: REQUEST_DATA_STREAM groups as ArduPilot maps them (GCS_Common.cpp stream tables).
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (mav.MSG_ID_SYS_STATUS, mav.MSG_ID_GPS_RAW_INT),
    mav.MAV_DATA_STREAM_POSITION: (mav.MSG_ID_GLOBAL_POSITION_INT,),
    mav.MAV_DATA_STREAM_EXTRA1: (mav.MSG_ID_ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA2: (mav.MSG_ID_VFR_HUD,),
}
#: Version reported in AUTOPILOT_VERSION: 4.5.0 "official" (FIRMWARE_VERSION_TYPE 255).
FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | 255
CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
)
_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_GEOFENCE
)



# ----------------------------------------------------------------------------------
# Streams
# ----------------------------------------------------------------------------------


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


# ----------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------


@dataclass(slots=True)
class Param:
    name: str
    value: float
    type: int = mav.MAV_PARAM_TYPE_REAL32


class ParamTable:
    """A small ArduPlane-flavoured parameter set; values as float32, like the wire."""

    def __init__(self, params: Iterable[Param]) -> None:
        self._params = {p.name: Param(p.name, f32(p.value), p.type) for p in params}
        self._order = list(self._params)

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: object) -> bool:
        return name in self._params

    def get(self, name: str) -> Param | None:
        return self._params.get(name)

    def by_index(self, index: int) -> Param | None:
        return self._params[self._order[index]] if 0 <= index < len(self._order) else None

    def index(self, name: str) -> int:
        return self._order.index(name)

    def set(self, name: str, value: float) -> Param | None:
        """Set ``name``; None if there is no such parameter (ArduPilot then ignores it)."""
        param = self._params.get(name)
        if param is None or not math.isfinite(value):
            return None
        if param.type == mav.MAV_PARAM_TYPE_INT32:
            value = float(round(value))
        param.value = f32(value)
        return param

    def __iter__(self) -> Any:
        return (self._params[n] for n in self._order)


def default_params(world: World, modes: GuidedModeMachine, system_id: int) -> ParamTable:
    """The parameters a client can read and tune, named as ArduPlane names them."""
    lim = modes.limits
    return ParamTable(
        [
            Param("SYSID_THISMAV", system_id, mav.MAV_PARAM_TYPE_INT32),
            Param("ROLL_LIMIT_DEG", math.degrees(lim.roll_limit)),
            Param("AIRSPEED_MIN", lim.airspeed_min, mav.MAV_PARAM_TYPE_INT32),
            Param("AIRSPEED_MAX", lim.airspeed_max, mav.MAV_PARAM_TYPE_INT32),
            Param("AIRSPEED_CRUISE", lim.airspeed_cruise),
            Param("WP_LOITER_RAD", lim.loiter_radius, mav.MAV_PARAM_TYPE_INT32),
            Param("SIM_ROLL_TC", world.vehicle.roll_time_constant),
            Param("SIM_ACCEL_MAX", world.limits.accel_max),
            Param("FENCE_ENABLE", 1, mav.MAV_PARAM_TYPE_INT32),
        ]
    )


# ----------------------------------------------------------------------------------
# The endpoint
# ----------------------------------------------------------------------------------


class SimEndpoint:
    """MAVLink protocol handling of the simulated ArduPlane (see the module docstring)."""

    def __init__(
        self,
        link: Link,
        world: World,
        modes: GuidedModeMachine,
        *,
        params: ParamTable | None = None,
        intervals: dict[int, float] | None = None,
        fence: bool = False,
    ) -> None:
        self.link = link
        self.fence = fence
        self.world = world
        self.modes = modes
        self.system_id = link.system_id
        self.component_id = link.component_id
        self.params = params if params is not None else default_params(world, modes, self.system_id)
        self.streams = StreamScheduler(intervals)
        self.frame = world.scenario.origin.frame
        self.altitude = world.scenario.uav.altitude_m
        self.acks_sent = 0
        self.last_attitude_target: Message | None = None

    # -- time -----------------------------------------------------------------------

    @property
    def now(self) -> float:
        return self.world.time

    @property
    def time_boot_ms(self) -> int:
        return round(self.world.time * 1000.0)

    # -- outgoing -------------------------------------------------------------------

    def send_heartbeat(self) -> None:
        """HEARTBEAT as ArduPlane fills it (GCS_MAVLINK_Plane::base_mode)."""
        m = self.modes
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if m.mode == mav.PLANE_MODE_MANUAL:
            base |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif m.mode in (mav.PLANE_MODE_STABILIZE, mav.PLANE_MODE_FBWA, mav.PLANE_MODE_FBWB,
                        mav.PLANE_MODE_CRUISE):
            base |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if m.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        self.link.send(
            "HEARTBEAT",
            type=mav.MAV_TYPE_FIXED_WING,
            autopilot=mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode=base,
            custom_mode=m.mode,
            system_status=mav.MAV_STATE_ACTIVE if m.armed else mav.MAV_STATE_STANDBY,
            mavlink_version=3,
        )

    def poll_streams(self, *, skip: frozenset[int] = frozenset()) -> list[str]:
        """Send every stream due now (except ids in ``skip``); return the names sent."""
        sent = []
        for msg_id in self.streams.due(self.now):
            if msg_id in skip:
                continue
            self.send_message(msg_id)
            sent.append(STREAM_NAMES[msg_id])
        return sent

    def send_message(self, msg_id: int) -> bool:
        """Send one message by id if this endpoint can produce it."""
        if msg_id == mav.MSG_ID_GLOBAL_POSITION_INT:
            self.publish_position()
        elif msg_id == mav.MSG_ID_ATTITUDE:
            self.link.send("ATTITUDE", **wire.attitude(self.world.uav, self.world.vehicle.bank,
                                                       self.time_boot_ms))
        elif msg_id == mav.MSG_ID_VFR_HUD:
            uav = self.world.uav
            self.link.send("VFR_HUD", **wire.vfr_hud(uav, uav.speed, self.altitude))
        elif msg_id == mav.MSG_ID_SYS_STATUS:
            self.link.send("SYS_STATUS", **self._sys_status())
        elif msg_id == mav.MSG_ID_GPS_RAW_INT:
            self.link.send("GPS_RAW_INT", **self._gps_raw_int())
        elif msg_id == mav.MSG_ID_HOME_POSITION:
            self.link.send("HOME_POSITION", **self._home_position())
        elif msg_id == mav.MSG_ID_AUTOPILOT_VERSION:
            self.link.send("AUTOPILOT_VERSION", **self._autopilot_version())
        elif msg_id == mav.MSG_ID_HEARTBEAT:
            self.send_heartbeat()
        else:
            return False
        return True

    def publish_position(self) -> None:
        """GLOBAL_POSITION_INT of the vehicle now."""
        fields = wire.global_position_int(
            self.world.uav, self.frame, self.time_boot_ms, self.altitude
        )
        self.link.send("GLOBAL_POSITION_INT", **fields)

    def publish_radar(self, measurement: RadarMeasurement) -> None:
        """RADAR_TARGET_MEASUREMENT from the radar component."""
        self.link.send_as(
            mav.RADAR_COMPONENT_ID,
            "RADAR_TARGET_MEASUREMENT",
            **wire.radar_target_measurement(measurement),
        )

    def publish_zones(self, zones: Sequence[Zone]) -> None:
        """NO_FLY_ZONE for each reported zone, from the obstacle-sensor component."""
        for zone in zones:
            self.link.send_as(
                mav.OBSTACLE_SENSOR_COMPONENT_ID,
                "NO_FLY_ZONE",
                **wire.no_fly_zone(zone, self.frame, self.now),
            )

    # -- incoming -------------------------------------------------------------------

    def handle(self, msg: Message) -> None:
        """React to one received message (anything not for us is ignored)."""
        handler = self._handlers.get(msg.name)
        if handler is None:
            return
        try:
            handler(self, msg)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            # A malformed message (a field missing on an in-process bus, an infinite
            # parameter where an int is meant): drop it, never the receive loop.
            log.warning("ignoring malformed %s: %s", msg.name, exc)
            self.modes.rejected[f"malformed_{msg.name.lower()}"] += 1

    def _for_me(self, msg: Message, *, component: bool = True) -> bool:
        sysid = int(msg.get("target_system", 0))
        if sysid not in (0, self.system_id):
            return False
        if component:
            comp = int(msg.get("target_component", 0))
            return comp in (0, self.component_id)
        return True

    def _ack(self, msg: Message, command: int, result: int) -> None:
        self.acks_sent += 1
        self.link.send(
            "COMMAND_ACK",
            command=command,
            result=result,
            progress=0,
            result_param2=0,
            target_system=msg.src_system,
            target_component=msg.src_component,
        )

    def _on_set_attitude_target(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        if self.modes.set_attitude_target(msg.fields, self.now):
            self.last_attitude_target = msg

    def _on_command(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        command = int(msg["command"])
        if msg.name == "COMMAND_INT":
            params = [float(msg["param1"]), float(msg["param2"]), float(msg["param3"]),
                      float(msg["param4"]), float(msg["x"]), float(msg["y"]), float(msg["z"])]
        else:
            params = [float(msg[f"param{i}"]) for i in range(1, 8)]
        result, follow_up = self._command_result(command, params)
        self._ack(msg, command, result)
        if follow_up is not None:
            follow_up()

    def _command_result(self, command: int, p: list[float]) -> tuple[int, Any]:
        """MAV_RESULT of a command, and an optional action to run after the ACK."""
        if command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_message_interval(int(p[0]), p[1]), None
        if command == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            if msg_id not in STREAM_NAMES:
                return mav.MAV_RESULT_DENIED, None
            interval = self.streams.intervals.get(msg_id)
            us = -1 if interval is None else round(interval * 1e6)
            return mav.MAV_RESULT_ACCEPTED, lambda: self.link.send(
                "MESSAGE_INTERVAL", message_id=msg_id, interval_us=us
            )
        if command == mav.MAV_CMD_REQUEST_MESSAGE:
            msg_id = int(p[0])
            known = msg_id in STREAM_NAMES or msg_id in (
                mav.MSG_ID_AUTOPILOT_VERSION, mav.MSG_ID_HEARTBEAT
            )
            if not known:
                return mav.MAV_RESULT_DENIED, None
            return mav.MAV_RESULT_ACCEPTED, lambda: self.send_message(msg_id)
        if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return mav.MAV_RESULT_ACCEPTED, lambda: self.send_message(mav.MSG_ID_AUTOPILOT_VERSION)
        if command == mav.MAV_CMD_GET_HOME_POSITION:
            return mav.MAV_RESULT_ACCEPTED, lambda: self.send_message(mav.MSG_ID_HOME_POSITION)
        return self.modes.command(command, p, self.now), None

    def _set_message_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in STREAM_NAMES:
            return mav.MAV_RESULT_DENIED
        if interval_us == 0:
            self.streams.reset(msg_id)
        elif interval_us < 0:
            self.streams.set_interval(msg_id, None)
        else:
            self.streams.set_interval(msg_id, interval_us * 1e-6)
        return mav.MAV_RESULT_ACCEPTED

    def _on_request_data_stream(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        stream = int(msg["req_stream_id"])
        rate = float(msg["req_message_rate"])
        start = int(msg["start_stop"])
        groups = DATA_STREAM_GROUPS.values() if stream == mav.MAV_DATA_STREAM_ALL else (
            [DATA_STREAM_GROUPS[stream]] if stream in DATA_STREAM_GROUPS else []
        )
        for group in groups:
            for msg_id in group:
                self.streams.set_interval(msg_id, 1.0 / rate if start and rate > 0 else None)

    def _on_set_mode(self, msg: Message) -> None:
        if int(msg["target_system"]) not in (0, self.system_id):
            return
        result = self.modes.set_mode(int(msg["base_mode"]), int(msg["custom_mode"]), self.now)
        # ArduPilot acknowledges SET_MODE with a COMMAND_ACK whose command is the message id.
        self._ack(msg, mav.MSG_ID_SET_MODE, result)

    # -- parameters -----------------------------------------------------------------

    def _send_param(self, param: Any) -> None:
        self.link.send(
            "PARAM_VALUE",
            param_id=param.name,
            param_value=param.value,
            param_type=param.type,
            param_count=len(self.params),
            param_index=self.params.index(param.name),
        )

    def _on_param_request_list(self, msg: Message) -> None:
        if self._for_me(msg):
            for param in self.params:
                self._send_param(param)

    def _on_param_request_read(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        index = int(msg["param_index"])
        param = self.params.by_index(index) if index >= 0 else self.params.get(str(msg["param_id"]))
        if param is not None:
            self._send_param(param)

    def _on_param_set(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        param = self.params.set(str(msg["param_id"]), float(msg["param_value"]))
        if param is None:
            return
        self._apply_param(param)
        self._send_param(param)

    def _apply_param(self, param: Param) -> None:
        """Feed tunable parameters back into the mode machine and the airframe."""
        lim = self.modes.limits
        if param.name == "ROLL_LIMIT_DEG":
            bank_max = self.world.limits.bank_max
            self.modes.limits = replace(lim, roll_limit=min(math.radians(param.value), bank_max))
        elif param.name == "AIRSPEED_MIN":
            self.modes.limits = replace(lim, airspeed_min=param.value)
        elif param.name == "AIRSPEED_MAX":
            self.modes.limits = replace(lim, airspeed_max=param.value)
        elif param.name == "AIRSPEED_CRUISE":
            self.modes.limits = replace(lim, airspeed_cruise=param.value)
        elif param.name == "WP_LOITER_RAD":
            self.modes.limits = replace(lim, loiter_radius=param.value)
        elif param.name == "SIM_ROLL_TC":
            self.world.vehicle.roll_time_constant = max(0.0, param.value)

    # -- mission protocol -----------------------------------------------------------

    def fence_items(self) -> list[dict[str, Any]]:
        """MISSION_ITEM_INT fields (less targets and seq) of the fence: one exclusion
        circle of radius r_nofly (the semi-major axis for an ellipse) per static zone.

        Empty unless the endpoint serves a fence (``--fence``): a fenced zone is known
        to the companion from the start, before its obstacle sensor reports it, which
        is a different experiment from the paper's (and from the campaign's)."""
        items: list[dict[str, Any]] = []
        if not self.fence:
            return items
        for zone in self.world.zones:
            if zone.vel_north != 0.0 or zone.vel_east != 0.0:
                continue
            lat, lon, _ = self.frame.to_geodetic(zone.north, zone.east)
            items.append({
                "frame": mav.MAV_FRAME_GLOBAL,
                "command": mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                "current": 0,
                "autocontinue": 0,
                "param1": f32(zone.r_nofly),
                "param2": 0.0,  # inclusion group (unused for exclusions)
                "param3": 0.0,
                "param4": 0.0,
                "x": round(lat * 1e7),
                "y": round(lon * 1e7),
                "z": 0.0,
            })
        return items

    def _mission_items(self, mission_type: int) -> list[dict[str, Any]] | None:
        if mission_type == mav.MAV_MISSION_TYPE_FENCE:
            return self.fence_items()
        if mission_type in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_RALLY):
            return []
        return None

    def _on_mission_request_list(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        mission_type = int(msg.get("mission_type", 0))
        items = self._mission_items(mission_type)
        if items is None:
            self._mission_ack(msg, mav.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        self.link.send(
            "MISSION_COUNT",
            target_system=msg.src_system,
            target_component=msg.src_component,
            count=len(items),
            mission_type=mission_type,
        )

    def _on_mission_request(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        mission_type = int(msg.get("mission_type", 0))
        items = self._mission_items(mission_type)
        seq = int(msg["seq"])
        if items is None or not 0 <= seq < len(items):
            self._mission_ack(msg, mav.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        item = dict(items[seq])
        name = "MISSION_ITEM_INT"
        if msg.name == "MISSION_REQUEST":  # the deprecated float form asks for MISSION_ITEM
            name = "MISSION_ITEM"
            item["x"] = item["x"] * 1e-7
            item["y"] = item["y"] * 1e-7
        self.link.send(
            name,
            target_system=msg.src_system,
            target_component=msg.src_component,
            seq=seq,
            mission_type=mission_type,
            **item,
        )

    def _on_mission_upload(self, msg: Message) -> None:
        if self._for_me(msg):
            self._mission_ack(msg, mav.MAV_MISSION_UNSUPPORTED, int(msg.get("mission_type", 0)))

    def _mission_ack(self, msg: Message, result: int, mission_type: int) -> None:
        self.link.send(
            "MISSION_ACK",
            target_system=msg.src_system,
            target_component=msg.src_component,
            type=result,
            mission_type=mission_type,
        )

    # -- message builders -----------------------------------------------------------

    def _sys_status(self) -> dict[str, Any]:
        health = _SENSORS
        if self._inside_fence():
            health &= ~mav.MAV_SYS_STATUS_GEOFENCE  # as ArduPilot flags a breach
        return {
            "onboard_control_sensors_present": _SENSORS,
            "onboard_control_sensors_enabled": _SENSORS,
            "onboard_control_sensors_health": health,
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

    def _inside_fence(self) -> bool:
        """Whether the vehicle is inside a static zone's no-fly circle (a fence breach)."""
        uav = self.world.uav
        return any(
            zone.vel_north == 0.0
            and zone.vel_east == 0.0
            and math.hypot(uav.north - zone.north, uav.east - zone.east) <= zone.r_nofly
            for zone in self.world.zones
        )

    def _gps_raw_int(self) -> dict[str, Any]:
        uav = self.world.uav
        lat, lon, alt = self.frame.to_geodetic(uav.north, uav.east, -self.altitude)
        return {
            "time_usec": round(self.now * 1e6),
            "fix_type": mav.GPS_FIX_TYPE_3D_FIX,
            "lat": round(lat * 1e7),
            "lon": round(lon * 1e7),
            "alt": round(alt * 1000.0),
            "eph": 100,
            "epv": 150,
            "vel": min(65534, round(uav.speed * 100.0)),
            "cog": round(math.degrees(uav.course) % 360.0 * 100.0) % 36000,
            "satellites_visible": 12,
        }

    def _home_position(self) -> dict[str, Any]:
        origin = self.world.scenario.origin
        return {
            "latitude": round(origin.lat_deg * 1e7),
            "longitude": round(origin.lon_deg * 1e7),
            "altitude": round(origin.alt_m * 1000.0),
            "x": 0.0,
            "y": 0.0,
            "z": 0.0,
            "q": [1.0, 0.0, 0.0, 0.0],
            "approach_x": 0.0,
            "approach_y": 0.0,
            "approach_z": 0.0,
            "time_usec": round(self.now * 1e6),
        }

    def _autopilot_version(self) -> dict[str, Any]:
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
            "uid": self.system_id,
        }

    _handlers: ClassVar[dict[str, Any]] = {
        "SET_ATTITUDE_TARGET": _on_set_attitude_target,
        "COMMAND_LONG": _on_command,
        "COMMAND_INT": _on_command,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "SET_MODE": _on_set_mode,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission_request_list,
        "MISSION_REQUEST_INT": _on_mission_request,
        "MISSION_REQUEST": _on_mission_request,
        "MISSION_COUNT": _on_mission_upload,
        "MISSION_CLEAR_ALL": _on_mission_upload,
    }
