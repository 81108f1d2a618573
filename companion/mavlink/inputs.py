"""Handlers of :class:`~companion.mavlink.vehicle.MavlinkVehicle` for zones, ADS-B, the
autopilot's FENCE_STATUS, PARAM_VALUE (its limits) and COMMAND_ACK: each takes the
vehicle and one message that passed its routing checks (a bad field raises
``ValueError(reason)``, counted there).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from companion.mavlink import constants as mc
from companion.mavlink.autopilot_limits import FENCE_PARAMS
from companion.mavlink.message import Message
from companion.mavlink.messages import adsb_zone, zone_from_fields
from companion.mavlink.params import param_id
from companion.stats import MAX_REJECT_REASONS

if TYPE_CHECKING:
    from companion.mavlink.vehicle import MavlinkVehicle

#: ADSB_VEHICLE.flags: the altitude is valid (ADSB_FLAGS_VALID_ALTITUDE, common.xml).
ADSB_FLAGS_VALID_ALTITUDE = 2

log = logging.getLogger("companion.mavlink.vehicle")

__all__ = ["OUR_COMMANDS", "on_adsb", "on_command_ack", "on_fence_status", "on_param_value",
           "on_zone"]

#: Commands the companion sends: an ACK of any other is not an answer to us.
OUR_COMMANDS = frozenset({mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MAV_CMD_REQUEST_MESSAGE,
                          mc.MAV_CMD_GUIDED_CHANGE_SPEED, mc.MAV_CMD_DO_CHANGE_SPEED,
                          mc.MAV_CMD_DO_REPOSITION})


def on_zone(v: MavlinkVehicle, msg: Message) -> None:
    frame = v.origin.frame
    if frame is None:
        v.stats.reject("waiting_for_origin")
        return
    zone, active = zone_from_fields(msg.fields, frame)
    if active:
        if not v.zones.put("nfz", zone.zone_id, zone, v.autopilot_now()):
            v.stats.reject("zone_overflow")
    else:
        v.zones.drop("nfz", zone.zone_id)


def on_adsb(v: MavlinkVehicle, msg: Message) -> None:
    obs = v.config.obstacles
    frame = v.origin.frame
    if not obs.use_adsb:
        return
    if frame is None:
        v.stats.reject("waiting_for_origin")
        return
    now = v.autopilot_now()
    zone = adsb_zone(msg.fields, frame, now, obs.adsb_protection_radius_m,
                     obs.adsb_danger_radius_m)
    if not within_band(v, msg, obs.adsb_vertical_band_m):
        v.zones.drop("adsb", zone.zone_id)  # above or below us: no threat in the plane
        return
    if not v.zones.put("adsb", zone.zone_id, zone, now):
        v.stats.reject("zone_overflow")


def within_band(v: MavlinkVehicle, msg: Message, band_m: float | None) -> bool:
    """Whether ADSB_VEHICLE traffic is within ``band_m`` of our altitude (both AMSL:
    GLOBAL_POSITION_INT's ``alt`` and ADSB_VEHICLE's ``altitude``, mm); True without a
    band, a valid altitude (``ADSB_FLAGS_VALID_ALTITUDE``) or a position of ours."""
    last = v.history.latest
    if band_m is None or last is None or not int(msg["flags"]) & ADSB_FLAGS_VALID_ALTITUDE:
        return True
    return abs(int(msg["altitude"]) * 1e-3 - last.altitude_m) <= band_m


def on_fence_status(v: MavlinkVehicle, msg: Message) -> None:
    """FENCE_STATUS: a breach (``breach_status`` != 0) stands the companion down."""
    held = v.watch.stand_down
    v.watch.on_fence(bool(int(msg["breach_status"])))
    if v.watch.stand_down and not held:
        v.hold = None  # the forced roll stops at once
        log.warning("autopilot: %s: standing down", v.watch.stand_down)


def on_param_value(v: MavlinkVehicle, msg: Message) -> None:
    """The autopilot's answer to our PARAM_REQUEST_READ of its limits."""
    name = param_id(msg.fields)
    if not v.autopilot_limits.on_value(name, float(msg["param_value"])):
        return
    if name in FENCE_PARAMS:
        v.refresh_fence()
        return
    v.limits_changed = True
    refusal = v.autopilot_limits.refusal
    if refusal and not v.refused:
        v.refused = True
        v.hold = None
        log.error("autopilot is a QuadPlane with Q_ENABLE=1 and Q_GUIDED_MODE=1: GUIDED "
                  "flies it as a VTOL and ignores roll setpoints; the companion will not "
                  "command it")
        v.outbox.statustext(f"FAULT {refusal}", mc.MAV_SEVERITY_ERROR)


def on_command_ack(v: MavlinkVehicle, msg: Message) -> None:
    result = int(msg["result"])
    cmd = int(msg["command"])
    if cmd not in OUR_COMMANDS:
        v.stats.reject("command_ack_not_ours")
        return
    if cmd in (mc.MAV_CMD_GUIDED_CHANGE_SPEED, mc.MAV_CMD_DO_CHANGE_SPEED):
        v.speed_acks += 1  # any answer: retrying cannot change it
    if (cmd == mc.MAV_CMD_GUIDED_CHANGE_SPEED and result == mc.MAV_RESULT_UNSUPPORTED
            and not v.outbox.speed_by_do_change):
        v.outbox.speed_by_do_change = True
        log.warning("autopilot has no GUIDED_CHANGE_SPEED: airspeeds go as DO_CHANGE_SPEED")
        v.outbox.statustext("speed by DO_CHANGE_SPEED", mc.MAV_SEVERITY_WARNING)
        if v.hold is not None and v.hold.speed is not None:  # this decision's, again
            v.outbox.change_speed(*v.hold.speed)
        return
    if result not in (mc.MAV_RESULT_ACCEPTED, mc.MAV_RESULT_IN_PROGRESS):
        key = f"command_{cmd}_result_{result}"
        seen = v.stats.rejected
        if key not in seen and len(seen) < MAX_REJECT_REASONS:
            # A stream the autopilot cannot produce (WIND on a non-ArduPilot) is benign.
            level = logging.INFO if cmd == mc.MAV_CMD_SET_MESSAGE_INTERVAL else logging.WARNING
            log.log(level, "autopilot refused command %d (result %d)", cmd, result)
        v.stats.reject(key)
