"""The MAVLink vehicle port's message handlers, and the :class:`VehicleState` they share.

Each handler takes one message that passed the routing rules
(:mod:`companion.mavlink.router`) and the state holders it changes (the zone book,
the autopilot watch, its limits, the outbox, the origin, the radar queue, or the few
values of :class:`VehicleState`), never the whole vehicle. A bad field raises
``ValueError(reason)`` (or a ``KeyError``/``TypeError``), counted by the caller.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from companion.config import ObstaclesSection
from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.autopilot_limits import FENCE_PARAMS, AutopilotLimits
from companion.mavlink.fence import FenceDownloader
from companion.mavlink.message import Message
from companion.mavlink.messages import (
    MAX_BEARING_STD_RAD,
    adsb_zone,
    radar_from_fields,
    uav_state_from_global_position,
    wind_vector,
    zone_from_fields,
)
from companion.mavlink.outbox import BankHold, Outbox
from companion.mavlink.params import param_id
from companion.stats import MAX_REJECT_REASONS, ServiceStats
from companion.vehicle.history import StateSample
from companion.vehicle.origin import OriginResolver
from companion.vehicle.radar import RadarQueue
from companion.vehicle.watch import AutopilotWatch
from companion.vehicle.zones import ZoneBook

#: ADSB_VEHICLE.flags: the altitude is valid (ADSB_FLAGS_VALID_ALTITUDE, common.xml).
ADSB_FLAGS_VALID_ALTITUDE = 2

log = logging.getLogger("companion.mavlink.vehicle")

__all__ = ["ADSB_FLAGS_VALID_ALTITUDE", "OUR_COMMANDS", "VehicleState", "on_adsb",
           "on_command_ack", "on_fence_status", "on_heartbeat", "on_home", "on_mission",
           "on_mission_ack",
           "on_param_value", "on_position", "on_radar", "on_wind", "on_zone", "within_band"]

#: Commands the companion sends: an ACK of any other is not an answer to us.
OUR_COMMANDS = frozenset({mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MAV_CMD_REQUEST_MESSAGE,
                          mc.MAV_CMD_GUIDED_CHANGE_SPEED, mc.MAV_CMD_DO_CHANGE_SPEED,
                          mc.MAV_CMD_DO_REPOSITION})


@dataclass(slots=True)
class VehicleState:
    """What the port learned beyond its state holders, and the bank it holds."""

    hold: BankHold | None = None  # the bank setpoint kept alive, None: released
    wind: tuple[float, float] = (0.0, 0.0)  # WIND's, as the velocity it blows towards
    home: tuple[float, float] | None = None  # lat, lon of HOME_POSITION
    limits_changed: bool = False  # new autopilot limits for the decision step
    refused: bool = False  # the vehicle is one the companion must not fly
    speed_acks: int = 0  # COMMAND_ACKs of MAV_CMD_GUIDED_CHANGE_SPEED received
    notes: list[str] = field(default_factory=list)  # for the next decision's record


def on_heartbeat(msg: Message, watch: AutopilotWatch, clock: Callable[[], float]) -> bool:
    """The autopilot's HEARTBEAT (arming, mode, a critical state) into ``watch``; True
    when the autopilot (re)appeared, else a change is logged."""
    before = (watch.armed, watch.mode_name, watch.stand_down)
    custom = int(msg["custom_mode"])
    appeared = watch.on_heartbeat(
        armed=bool(int(msg["base_mode"]) & mc.MAV_MODE_FLAG_SAFETY_ARMED),
        guided=custom == mc.PLANE_MODE_GUIDED,
        mode_name=mc.PLANE_MODE_NAMES.get(custom, f"mode {custom}"), now=clock(),
        critical=int(msg.get("system_status", 0) or 0) >= mc.MAV_STATE_CRITICAL)
    if not appeared and before != (watch.armed, watch.mode_name, watch.stand_down):
        log.info("autopilot: %s", "armed, GUIDED" if watch.may_command else watch.why_not())
    return appeared


def on_position(msg: Message, origin: OriginResolver, autopilot_component: int,
                stats: ServiceStats, clock: Callable[[], float],
                refresh_fence: Callable[[], None]) -> StateSample | None:
    """GLOBAL_POSITION_INT of the autopilot as a state sample (AMSL altitude), None
    while the origin is unknown (counted); the first one may fix the origin."""
    if msg.src_component != autopilot_component:
        stats.reject("position_not_from_autopilot")
        return None
    had_frame = origin.frame is not None
    frame = origin.on_position(int(msg["lat"]) * 1e-7, int(msg["lon"]) * 1e-7,
                               int(msg["alt"]) * 1e-3, clock())
    if frame is None:
        stats.reject("waiting_for_origin")
        return None
    if not had_frame:
        refresh_fence()
    _, state, alt = uav_state_from_global_position(msg.fields, frame)
    if not all(math.isfinite(v) for v in (state.north, state.east, state.speed, alt)):
        raise ValueError("position_not_finite")
    return StateSample(int(msg["time_boot_ms"]), state, alt)


def on_home(msg: Message, origin: OriginResolver, state: VehicleState,
            refresh_fence: Callable[[], None]) -> None:
    lat, lon = int(msg["latitude"]) * 1e-7, int(msg["longitude"]) * 1e-7
    origin.on_home(lat, lon, int(msg["altitude"]) * 1e-3)
    state.home = (lat, lon)  # the centre of FENCE_RADIUS
    refresh_fence()


def on_radar(msg: Message, radar: RadarQueue, sigma_phi: float) -> None:
    meas = radar_from_fields(msg.fields)
    if (meas.bearing_std or sigma_phi * meas.range) > MAX_BEARING_STD_RAD:
        raise ValueError("radar_too_uncertain")  # the model's bearing std at this range
    radar.add(int(msg["time_usec"]), meas)


def on_wind(msg: Message, state: VehicleState) -> None:
    direction, speed = float(msg["direction"]), float(msg["speed"])
    if not (math.isfinite(direction) and math.isfinite(speed) and 0.0 <= speed < 100.0):
        raise ValueError("wind_bad_value")
    state.wind = wind_vector(direction, speed)


def on_mission(msg: Message, fence: FenceDownloader, clock: Callable[[], float],
               refresh_fence: Callable[[], None]) -> None:
    """MISSION_COUNT or MISSION_ITEM_INT of the fence download."""
    take = fence.on_count if msg.name == "MISSION_COUNT" else fence.on_item
    if take(msg.fields, clock()):
        refresh_fence()


def on_mission_ack(msg: Message, fence: FenceDownloader, state: VehicleState,
                   outbox: Outbox) -> None:
    """MISSION_ACK: the autopilot refused the fence download (said in the log, to the
    ground station and in the next decision's record)."""
    note = fence.on_ack(msg.fields)
    if note:
        state.notes.append(note)
        outbox.statustext("fence download unsupported" if fence.refused ==
                          mc.MAV_MISSION_UNSUPPORTED else "fence download refused",
                          mc.MAV_SEVERITY_WARNING)


def on_zone(msg: Message, zones: ZoneBook, frame: LocalFrame | None, now: float,
            stats: ServiceStats) -> None:
    """NO_FLY_ZONE: a zone put (active) or dropped (flags bit 0 clear: the sensor's word
    that it is inactive), at autopilot time ``now``."""
    if frame is None:
        stats.reject("waiting_for_origin")
        return
    zone, active = zone_from_fields(msg.fields, frame)
    if active:
        if not zones.put("nfz", zone.zone_id, zone, now):
            stats.reject("zone_overflow")
    else:
        zones.drop("nfz", zone.zone_id)


def on_adsb(msg: Message, zones: ZoneBook, frame: LocalFrame | None, now: float,
            latest: StateSample | None, obs: ObstaclesSection, stats: ServiceStats) -> None:
    """ADSB_VEHICLE: traffic as a moving zone, while within the vertical band."""
    if not obs.use_adsb:
        return
    if frame is None:
        stats.reject("waiting_for_origin")
        return
    zone = adsb_zone(msg.fields, frame, now, obs.adsb_protection_radius_m,
                     obs.adsb_danger_radius_m)
    if not within_band(msg, latest, obs.adsb_vertical_band_m):
        zones.drop("adsb", zone.zone_id, "outside the vertical band")  # no threat in the plane
        return
    if not zones.put("adsb", zone.zone_id, zone, now):
        stats.reject("zone_overflow")


def within_band(msg: Message, latest: StateSample | None, band_m: float | None) -> bool:
    """Whether ADSB_VEHICLE traffic is within ``band_m`` of our altitude (both AMSL:
    GLOBAL_POSITION_INT's ``alt`` and ADSB_VEHICLE's ``altitude``, mm); True without a
    band, a valid altitude (``ADSB_FLAGS_VALID_ALTITUDE``) or a position of ours."""
    if band_m is None or latest is None or not int(msg["flags"]) & ADSB_FLAGS_VALID_ALTITUDE:
        return True
    return abs(int(msg["altitude"]) * 1e-3 - latest.altitude_m) <= band_m


def on_fence_status(msg: Message, watch: AutopilotWatch, state: VehicleState) -> None:
    """FENCE_STATUS: a breach (``breach_status`` != 0) stands the companion down."""
    held = watch.stand_down
    watch.on_fence(bool(int(msg["breach_status"])))
    if watch.stand_down and not held:
        state.hold = None  # the forced roll stops at once
        log.warning("autopilot: %s: standing down", watch.stand_down)


def on_param_value(msg: Message, limits: AutopilotLimits, state: VehicleState,
                   outbox: Outbox, refresh_fence: Callable[[], None]) -> None:
    """The autopilot's answer to our PARAM_REQUEST_READ of its limits."""
    name = param_id(msg.fields)
    if not limits.on_value(name, float(msg["param_value"])):
        return
    if name in FENCE_PARAMS:
        refresh_fence()
        return
    if limits.newly_applied():
        state.limits_changed = True
        state.notes.append(limits.note)
        log.info("%s", limits.note)
        outbox.statustext(limits.short(), mc.MAV_SEVERITY_INFO)
    refusal = limits.refusal
    if refusal and not state.refused:
        state.refused = True
        state.hold = None
        log.error("autopilot is a QuadPlane with Q_ENABLE=1 and Q_GUIDED_MODE=1: GUIDED "
                  "flies it as a VTOL and ignores roll setpoints; the companion will not "
                  "command it")
        outbox.statustext(f"FAULT {refusal}", mc.MAV_SEVERITY_ERROR)


def on_command_ack(msg: Message, state: VehicleState, outbox: Outbox,
                   stats: ServiceStats) -> None:
    """COMMAND_ACK of a command of ours. One addressed to another system or component
    never gets here (:func:`~companion.mavlink.router.route`); ArduPlane 4.1 sends
    its ACKs broadcast (target 0/0, ``GCS_MAVLINK::handle_command_long()`` answering on
    the channel the command came in), so a broadcast one is taken only if we sent that
    command within :data:`~companion.mavlink.outbox.ACK_TIMEOUT_S`: else it answers
    someone else's (a ground station's behind the same router)."""
    result = int(msg["result"])
    cmd = int(msg["command"])
    if cmd not in OUR_COMMANDS:
        stats.reject("command_ack_not_ours")
        return
    broadcast = not int(msg.get("target_system", 0) or 0) and \
        not int(msg.get("target_component", 0) or 0)
    if broadcast and not outbox.sent_within(cmd):
        stats.reject("command_ack_not_ours")
        return
    if cmd in (mc.MAV_CMD_GUIDED_CHANGE_SPEED, mc.MAV_CMD_DO_CHANGE_SPEED):
        state.speed_acks += 1  # any answer: retrying cannot change it
    if (cmd == mc.MAV_CMD_GUIDED_CHANGE_SPEED and result == mc.MAV_RESULT_UNSUPPORTED
            and not outbox.speed_by_do_change):
        outbox.speed_by_do_change = True
        log.warning("autopilot has no GUIDED_CHANGE_SPEED: airspeeds go as DO_CHANGE_SPEED")
        outbox.statustext("speed by DO_CHANGE_SPEED", mc.MAV_SEVERITY_WARNING)
        if state.hold is not None and state.hold.speed is not None:  # this decision's, again
            outbox.change_speed(*state.hold.speed)
        return
    if result not in (mc.MAV_RESULT_ACCEPTED, mc.MAV_RESULT_IN_PROGRESS):
        key = f"command_{cmd}_result_{result}"
        seen = stats.rejected
        if key not in seen and len(seen) < MAX_REJECT_REASONS:
            # A stream the autopilot cannot produce (WIND on a non-ArduPilot) is benign.
            level = logging.INFO if cmd == mc.MAV_CMD_SET_MESSAGE_INTERVAL else logging.WARNING
            log.log(level, "autopilot refused command %d (result %d)", cmd, result)
        stats.reject(key)
