"""Where a received message goes: the routing rules of the MAVLink vehicle port, pure.

Only the vehicle's system is listened to. Its autopilot component alone may send what
the port acts on as the autopilot's word (:data:`AUTOPILOT_ONLY`); radar, NO_FLY_ZONE
and ADS-B come from any component of the vehicle's system but the companion's own;
a MAVLink ADS-B receiver may have a system id of its own; another system's messages
are the target beacon's to judge (:mod:`companion.mavlink.beacon`, which counts a
stranger as ``foreign_system``).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from enum import Enum

from companion.mavlink.message import Message

__all__ = ["ADDRESSED", "AUTOPILOT_ONLY", "Addressing", "Route", "for_us",
           "heartbeat_refusal", "route"]

#: Messages taken only from the autopilot component (HEARTBEAT and GLOBAL_POSITION_INT
#: check it in their handlers); radar, NO_FLY_ZONE and ADS-B come from any component
#: of the vehicle's system but the companion's own.
AUTOPILOT_ONLY = frozenset({"HOME_POSITION", "WIND", "MISSION_COUNT", "MISSION_ITEM_INT",
                            "MISSION_ACK", "COMMAND_ACK", "FENCE_STATUS", "PARAM_VALUE"})
#: Messages addressed to a component: ignored (counted) unless addressed to us.
ADDRESSED = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK", "COMMAND_ACK"})


class Route(Enum):
    """Where an accepted message goes: its handler, or the beacon's judgement."""

    HANDLE = "handle"
    BEACON = "beacon"


@dataclass(frozen=True, slots=True)
class Addressing:
    """Who is who: the vehicle's system id (None until known), the companion's own
    component, the autopilot's, and the system ids of MAVLink ADS-B receivers."""

    vehicle_id: int | None
    component_id: int
    autopilot_component: int
    adsb_receivers: Collection[int] = ()


def route(msg: Message, at: Addressing) -> Route | str:
    """Where ``msg`` (one with a handler, after the autopilot's first heartbeat) goes:
    a :class:`Route`, or the reason it is rejected (counted by the caller)."""
    if at.vehicle_id is None:
        return "no_vehicle_yet"
    if msg.name == "ADSB_VEHICLE" and msg.src_system in at.adsb_receivers:
        return Route.HANDLE  # a MAVLink ADS-B receiver with its own system id
    if msg.src_system != at.vehicle_id:  # the target's beacon, else foreign_system
        return Route.BEACON
    if msg.src_component == at.component_id:
        return "own_identity"  # an echo of our own traffic, or a spoof
    if msg.name in AUTOPILOT_ONLY and msg.src_component != at.autopilot_component:
        return f"{msg.name.lower()}_not_from_autopilot"
    if msg.name in ADDRESSED and not for_us(msg, at.vehicle_id, at.component_id):
        return "not_for_us"
    return Route.HANDLE


def for_us(msg: Message, vehicle_id: int | None, component_id: int) -> bool:
    """Whether an addressed message targets us (0 = broadcast, as MAVLink routes)."""
    try:
        sysid = int(msg.get("target_system", 0) or 0)
        comp = int(msg.get("target_component", 0) or 0)
    except (TypeError, ValueError):
        return False
    return sysid in (0, vehicle_id) and comp in (0, component_id)


def heartbeat_refusal(msg: Message, vehicle_id: int | None) -> str:
    """Why a HEARTBEAT is not the vehicle's ("" if it may be): the broadcast system id
    is no vehicle's, and another system than the vehicle's is foreign."""
    if msg.src_system == 0:
        return "bad_system_id"
    return "foreign_system" if vehicle_id not in (None, msg.src_system) else ""
