"""The simulated ArduPlane's MAVLink endpoint over a :class:`~companion.mavlink.transports.Link`.

Speaks as the autopilot (component 1) of the vehicle's system, and as two further
components of the same system: the radar (``RADAR_TARGET_MEASUREMENT``) and the
obstacle sensor (``NO_FLY_ZONE``). It answers what real ground stations and the
companion ask of ArduPlane: heartbeat (``system_status`` from
``GCS_MAVLINK_Plane::vehicle_system_status()``), telemetry streams honouring
``SET_MESSAGE_INTERVAL`` and ``REQUEST_DATA_STREAM`` (:mod:`sim_autopilot.mavlink.streams`),
``COMMAND_ACK`` for every command addressed to it, ``AUTOPILOT_VERSION`` /
``HOME_POSITION`` on request, the parameter protocol over the vehicle's parameter table
(:mod:`sim_autopilot.autopilot.params`), the mission protocol (the fence:
:mod:`sim_autopilot.mavlink.mission`), ``STATUSTEXT`` for what the autopilot has to say, and
mode changes. Flight behaviour lives in :mod:`sim_autopilot.autopilot.modes`.

ArduPilot handles a COMMAND_LONG as the COMMAND_INT it converts it into
(``GCS_MAVLINK::try_command_long_as_command_int()``): frame GLOBAL, and for the commands
that carry a location (DO_REPOSITION ...) param5/param6 scaled by 1e7 into x/y.

The endpoint is driven by the runner: :meth:`SimEndpoint.handle` for each received
message, :meth:`SimEndpoint.poll_streams` / :meth:`SimEndpoint.send_heartbeat` on the
runner's schedule, and the ``publish_*`` methods for sensor data.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

from companion.mavlink import constants as mc
from companion.mavlink import messages as wire
from companion.mavlink.message import Message
from companion.mavlink.transports.base import Link
from companion.types import RadarMeasurement, Zone
from sim_autopilot.autopilot.commands import LOCATION_COMMANDS
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.autopilot.params import Param, ParamTable
from sim_autopilot.mavlink import autopilot_reports as report
from sim_autopilot.mavlink.mission import MissionServer, exclusion_circles, fence_items
from sim_autopilot.mavlink.streams import (
    ARDUPILOT_STREAMABLE,
    DATA_STREAM_GROUPS,
    MSG_ID_NAV_CONTROLLER_OUTPUT,
    MSG_ID_POSITION_TARGET_GLOBAL_INT,
    STREAM_NAMES,
    StreamScheduler,
    no_ap_message_text,
)
from sim_autopilot.world.airframe import nav_state
from sim_autopilot.world.beacon import BeaconPlayer
from sim_autopilot.world.world import World

log = logging.getLogger(__name__)

__all__ = ["SimEndpoint"]

#: ``record_breach()`` pushes FENCE_STATUS on a new breach, at most once a second.
_BREACH_NOTIFY_S = 1.0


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
        if params is not None:  # a table of the caller's: the vehicle flies by it
            modes.params = modes.fence.params = params
        self.params = modes.params
        self.params.set("SYSID_THISMAV", self.system_id)
        self.streams = StreamScheduler(intervals)
        self.frame = world.scenario.origin.frame
        self.altitude = world.scenario.uav.altitude_m
        self.acks_sent = 0
        #: The newest ``time_boot_ms`` of a setpoint in time (-1: none yet).
        self.newest_setpoint_ms = -1
        #: The stamp of the last setpoint offered to :meth:`apply_setpoint`, None when it was
        #: dropped unread (for another system, malformed or stale).
        self.setpoint_ms: int | None = None
        self._setpoint_taken = False
        items: list[dict[str, Any]] = []
        if fence:
            items = fence_items(world.zones, self.frame)
            modes.fence.load(exclusion_circles(world.zones))
        self.mission = MissionServer(link, items)
        self._breaches_seen = 0
        self._last_breach_push = -math.inf
        spec = world.scenario.target.beacon  # the target's beacon, relayed (world/beacon.py)
        self.beacon = BeaconPlayer(world, spec) if spec and spec.sysid != self.system_id else None
        self._radar_on = spec is None or spec.radar

    # -- time -----------------------------------------------------------------------

    @property
    def now(self) -> float:
        return self.world.time

    @property
    def time_boot_ms(self) -> int:
        return round(self.world.time * 1000.0)

    # -- outgoing -------------------------------------------------------------------

    def send_heartbeat(self) -> None:
        """HEARTBEAT as ArduPlane fills it (``GCS_MAVLINK_Plane::base_mode()``,
        ``vehicle_system_status()``)."""
        m = self.modes
        base = mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if m.mode == mc.PLANE_MODE_MANUAL:
            base |= mc.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif m.mode in (mc.PLANE_MODE_STABILIZE, mc.PLANE_MODE_FBWA, mc.PLANE_MODE_FBWB,
                        mc.PLANE_MODE_CRUISE):
            base |= mc.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:
            base |= mc.MAV_MODE_FLAG_GUIDED_ENABLED | mc.MAV_MODE_FLAG_STABILIZE_ENABLED
        if m.armed:
            base |= mc.MAV_MODE_FLAG_SAFETY_ARMED
        self.link.send(
            "HEARTBEAT",
            type=mc.MAV_TYPE_FIXED_WING,
            autopilot=mc.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode=base,
            custom_mode=m.mode,
            system_status=m.system_status(),
            mavlink_version=3,
        )

    def poll_streams(self, *, skip: frozenset[int] = frozenset()) -> list[str]:
        """Send every stream due now (except ids in ``skip``) and whatever the autopilot
        has to say (STATUSTEXT, a new breach's FENCE_STATUS); return the stream names."""
        self.flush_messages()
        sent = []
        for msg_id in self.streams.due(self.now):
            if msg_id in skip:
                continue
            if self.send_message(msg_id):
                sent.append(STREAM_NAMES[msg_id])
        self.publish_beacon()  # last: right before a lockstep step's position
        return sent

    def flush_messages(self) -> None:
        """STATUSTEXTs the mode machine queued, and FENCE_STATUS on a new breach."""
        modes = self.modes
        while modes.messages:
            severity, text = modes.messages.popleft()
            self.link.send("STATUSTEXT", severity=severity, text=text[:50], id=0, chunk_seq=0)
        count = modes.fence.breach_count
        if count != self._breaches_seen:
            self._breaches_seen = count
            if self.now - self._last_breach_push >= _BREACH_NOTIFY_S:
                self._last_breach_push = self.now
                self.send_message(mc.MSG_ID_FENCE_STATUS)

    def send_message(self, msg_id: int) -> bool:
        """Send one message by id if this endpoint can produce it (now)."""
        fields: dict[str, Any] | None
        if msg_id == mc.MSG_ID_GLOBAL_POSITION_INT:
            self.publish_position()
            return True
        if msg_id == mc.MSG_ID_HEARTBEAT:
            self.send_heartbeat()
            return True
        builder = self._builders.get(msg_id)
        if builder is None:
            return False
        fields = builder(self)
        if fields is None:
            return False
        self.link.send(STREAM_NAMES[msg_id], **fields)
        return True

    def _attitude(self) -> dict[str, Any]:
        v = self.world.vehicle
        return wire.attitude(self.world.uav, v.bank, self.time_boot_ms, heading=v.heading,
                             airspeed=v.airspeed)

    def _vfr_hud(self) -> dict[str, Any]:
        return wire.vfr_hud(self.world.uav, report.airspeed(self.world), self.altitude)

    _builders: ClassVar[dict[int, Callable[[SimEndpoint], dict[str, Any] | None]]] = {
        mc.MSG_ID_ATTITUDE: _attitude,
        mc.MSG_ID_VFR_HUD: _vfr_hud,
        mc.MSG_ID_SYS_STATUS: lambda ep: report.sys_status(ep.modes),
        mc.MSG_ID_GPS_RAW_INT: lambda ep: report.gps_raw_int(ep.world, ep.now, ep.altitude),
        mc.MSG_ID_HOME_POSITION: lambda ep: report.home_position(ep.world, ep.now),
        mc.MSG_ID_AUTOPILOT_VERSION: lambda ep: report.autopilot_version(ep.system_id),
        mc.MSG_ID_FENCE_STATUS: lambda ep: report.fence_status(ep.modes),
        mc.MSG_ID_WIND: lambda ep: report.wind_fields(ep.world),
        MSG_ID_NAV_CONTROLLER_OUTPUT:
            lambda ep: report.nav_controller_output(ep.world, ep.modes, ep.altitude),
        MSG_ID_POSITION_TARGET_GLOBAL_INT:
            lambda ep: report.position_target(ep.world, ep.modes, ep.time_boot_ms),
    }

    def publish_position(self) -> None:
        """GLOBAL_POSITION_INT of the vehicle now, as its GNSS has it (the scenario's
        navigation error; the in-process port reports the same)."""
        fields = wire.global_position_int(
            self.world.reported_uav, self.frame, self.time_boot_ms, self.altitude
        )
        self.link.send("GLOBAL_POSITION_INT", **fields)

    def publish_beacon(self) -> None:
        """The target beacon's GLOBAL_POSITION_INT when one is due, from its system id."""
        fields = self.beacon.due() if self.beacon is not None else None
        if self.beacon is None or fields is None:
            return
        self.link.set_system_id(self.beacon.sysid)
        try:
            self.link.send("GLOBAL_POSITION_INT", **fields)
        finally:
            self.link.set_system_id(self.system_id)

    def publish_radar(self, measurement: RadarMeasurement) -> None:
        """RADAR_TARGET_MEASUREMENT from the radar component (none: a silent radar)."""
        if not self._radar_on:
            return
        self.link.send_as(
            mc.RADAR_COMPONENT_ID,
            "RADAR_TARGET_MEASUREMENT",
            **wire.radar_target_measurement(measurement),
        )

    def publish_zones(self, zones: Sequence[Zone]) -> None:
        """NO_FLY_ZONE for each reported zone, from the obstacle-sensor component."""
        for zone in zones:
            self.link.send_as(
                mc.OBSTACLE_SENSOR_COMPONENT_ID,
                "NO_FLY_ZONE",
                **wire.no_fly_zone(zone, self.frame, self.now),
            )

    def fence_items(self) -> list[dict[str, Any]]:
        """The fence the endpoint serves (empty without ``--fence``)."""
        return list(self.mission.items)

    # -- incoming -------------------------------------------------------------------

    def handle(self, msg: Message) -> None:
        """React to one received message (anything not for us is ignored)."""
        handler = self._handlers.get(msg.name)
        if handler is None:
            return
        try:
            self.modes.observe(nav_state(self.world))
            handler(self, msg)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            # A malformed message (a field missing on an in-process bus, an infinite
            # parameter where an int is meant): drop it, never the receive loop.
            log.warning("ignoring malformed %s: %s", msg.name, exc)
            self.modes.rejected[f"malformed_{msg.name.lower()}"] += 1
        self.flush_messages()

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

    def apply_setpoint(self, msg: Message) -> bool:
        """Offer the companion's SET_ATTITUDE_TARGET to the mode machine; True when it
        flies it.

        Dropped before the machine sees it (:attr:`setpoint_ms` None): another system's,
        a malformed stamp, or one older than :attr:`newest_setpoint_ms`
        (``attitude_stale``), so a late re-send cannot undo a decision. Else the machine
        takes or refuses it as ArduPlane would (counted in ``modes.rejected``).
        """
        self.setpoint_ms = None
        if msg.get("target_system", 0) not in (0, self.system_id):
            return False
        try:
            stamp = int(msg["time_boot_ms"])
        except (KeyError, TypeError, ValueError):
            self.modes.rejected["malformed_set_attitude_target"] += 1
            return False
        if stamp < self.newest_setpoint_ms:
            self.modes.rejected["attitude_stale"] += 1
            return False
        self.setpoint_ms = self.newest_setpoint_ms = stamp
        self._setpoint_taken = False
        self.handle(msg)
        return self._setpoint_taken

    def _on_set_attitude_target(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        if self.modes.set_attitude_target(msg.fields, self.now):
            self._setpoint_taken = True

    def _on_command(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        command = int(msg["command"])
        if msg.name == "COMMAND_INT":
            frame = int(msg["frame"])
            params = [float(msg["param1"]), float(msg["param2"]), float(msg["param3"]),
                      float(msg["param4"]), int(msg["x"]), int(msg["y"]), float(msg["z"])]
        else:  # try_command_long_as_command_int()
            frame = mc.MAV_FRAME_GLOBAL
            params = [float(msg[f"param{i}"]) for i in range(1, 8)]
            scale = 1e7 if command in LOCATION_COMMANDS else 1.0
            for i in (4, 5):
                params[i] = 0 if math.isnan(params[i]) else int(params[i] * scale)
        result, follow_up = self._command_result(command, params, frame)
        self._ack(msg, command, result)
        if follow_up is not None:
            follow_up()

    def _command_result(self, command: int, p: list[float], frame: int) -> tuple[int, Any]:
        """MAV_RESULT of a command, and an optional action to run after the ACK."""
        if command == mc.MAV_CMD_SET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            result = self.streams.set_interval_us(msg_id, p[1])
            if result != mc.MAV_RESULT_ACCEPTED:
                self.modes.messages.append((mc.MAV_SEVERITY_INFO, no_ap_message_text(msg_id)))
            return result, None
        if command == mc.MAV_CMD_GET_MESSAGE_INTERVAL:
            # handle_command_get_message_interval(): 0 = not available, -1 = not streamed
            msg_id = int(p[0])
            if not 0 <= msg_id < 1 << 16:
                return mc.MAV_RESULT_FAILED, None  # not a MAVLink message id
            interval = self.streams.intervals.get(msg_id)
            us = -1 if interval is None else round(interval * 1e6)
            if msg_id not in ARDUPILOT_STREAMABLE:
                us = 0
            return mc.MAV_RESULT_ACCEPTED, lambda: self.link.send(
                "MESSAGE_INTERVAL", message_id=msg_id, interval_us=us
            )
        if command == mc.MAV_CMD_REQUEST_MESSAGE:  # handle_command_request_message()
            msg_id = int(p[0])
            if msg_id not in ARDUPILOT_STREAMABLE:
                return mc.MAV_RESULT_FAILED, None
            return mc.MAV_RESULT_ACCEPTED, lambda: self.send_message(msg_id)
        if command == mc.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return mc.MAV_RESULT_ACCEPTED, lambda: self.send_message(mc.MSG_ID_AUTOPILOT_VERSION)
        if command == mc.MAV_CMD_GET_HOME_POSITION:
            return mc.MAV_RESULT_ACCEPTED, lambda: self.send_message(mc.MSG_ID_HOME_POSITION)
        return self.modes.command(command, p, self.now, frame), None

    def _on_request_data_stream(self, msg: Message) -> None:
        if not self._for_me(msg):
            return
        stream = int(msg["req_stream_id"])
        rate = float(msg["req_message_rate"])
        start = int(msg["start_stop"])
        groups = DATA_STREAM_GROUPS.values() if stream == mc.MAV_DATA_STREAM_ALL else (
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
        self._ack(msg, mc.MSG_ID_SET_MODE, result)

    # -- parameters -----------------------------------------------------------------

    def _send_param(self, param: Param) -> None:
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
        """By index, or by name (index -1); an unknown one gets no answer, as ArduPilot."""
        if not self._for_me(msg):
            return
        index = int(msg["param_index"])
        param = self.params.by_index(index) if index >= 0 else self.params.get(str(msg["param_id"]))
        if param is not None:
            self._send_param(param)

    def _on_param_set(self, msg: Message) -> None:
        """Set and echo; an unknown name is ignored (no PARAM_VALUE), as ArduPilot. The
        vehicle reads its parameters live, so the new value acts at once."""
        if not self._for_me(msg):
            return
        param = self.params.set(str(msg["param_id"]), float(msg["param_value"]))
        if param is not None:
            self._send_param(param)

    def _on_mission(self, msg: Message) -> None:
        if self._for_me(msg):
            self.mission.handle(msg)

    _handlers: ClassVar[dict[str, Any]] = {
        "SET_ATTITUDE_TARGET": _on_set_attitude_target,
        "COMMAND_LONG": _on_command,
        "COMMAND_INT": _on_command,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "SET_MODE": _on_set_mode,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission,
        "MISSION_REQUEST_INT": _on_mission,
        "MISSION_REQUEST": _on_mission,
        "MISSION_COUNT": _on_mission,
        "MISSION_CLEAR_ALL": _on_mission,
    }
