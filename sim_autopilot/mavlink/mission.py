"""The simulated ArduPlane's mission protocol: the fence it serves, and nothing else.

With ``--fence`` the static obstacles are the vehicle's loaded fence: one
``MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION`` of radius r_nofly (the semi-major axis for an
ellipse) per static circle or ellipse, and per polygon a run of
``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION`` (or ``_INCLUSION`` for an inclusion
fence) items, one per vertex, each with param1 = the vertex count
(``AC_PolyFence_loader::write_fence()``), downloadable with MISSION_REQUEST_LIST /
MISSION_REQUEST(_INT) (mission_type FENCE) as ``MissionItemProtocol_Fence`` serves it,
and the same shapes are what the vehicle's own fence checks
(:class:`sim_autopilot.autopilot.fence.SimFence`). Missions and rally points are empty; uploads are
refused (MAV_MISSION_UNSUPPORTED).

Without ``--fence`` the fence list is empty: a fenced zone is known to the companion from
the start, before its obstacle sensor reports it, which is a different experiment from
the paper's (and from the campaign's). Polygons exist only as fence items (the obstacle
sensor's NO_FLY_ZONE carries circles and ellipses): without ``--fence`` the companion
never learns of them.
"""

from __future__ import annotations

from typing import Any

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.fence import POLYGON_VERTEX_EXCLUSION, POLYGON_VERTEX_INCLUSION
from companion.mavlink.message import Message
from companion.mavlink.messages import deg_e7, f32, from_deg_e7
from companion.mavlink.transports.base import Link
from companion.types import Zone
from sim_autopilot.autopilot.fence import ExclusionCircle, FencePolygon, FenceShape


def static_zones(zones: list[Zone]) -> list[Zone]:
    return [z for z in zones if z.vel_north == 0.0 and z.vel_east == 0.0]


def fence_shapes(zones: list[Zone]) -> list[FenceShape]:
    """The fence the vehicle loads, as served: the static circles' and ellipses' no-fly
    circles, and the polygons (exclusion and inclusion)."""
    return [ExclusionCircle(z.north, z.east, f32(z.r_nofly)) if z.kind != "polygon"
            else FencePolygon(z.outline(), z.inclusion) for z in static_zones(zones)]


#: The fence shapes under the name :mod:`sim_autopilot.mavlink.endpoint` loads them by.
exclusion_circles = fence_shapes


def _item(command: int, lat: float, lon: float, param1: float) -> dict[str, Any]:
    return {
        "frame": mc.MAV_FRAME_GLOBAL,
        "command": command,
        "current": 0,
        "autocontinue": 0,
        "param1": param1,  # circle: radius; polygon vertex: the polygon's vertex count
        "param2": 0.0,  # inclusion group (all inclusions in group 0)
        "param3": 0.0,
        "param4": 0.0,
        "x": deg_e7(lat),
        "y": deg_e7(lon),
        "z": 0.0,
    }


def fence_items(zones: list[Zone], frame: LocalFrame) -> list[dict[str, Any]]:
    """MISSION_ITEM_INT fields (less targets and seq) of the fence."""
    items: list[dict[str, Any]] = []
    for zone in static_zones(zones):
        if zone.kind != "polygon":
            lat, lon, _ = frame.to_geodetic(zone.north, zone.east)
            items.append(_item(mc.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, lat, lon,
                               f32(zone.r_nofly)))
            continue
        command = (POLYGON_VERTEX_INCLUSION if zone.inclusion
                   else POLYGON_VERTEX_EXCLUSION)
        outline = zone.outline()
        for n, e in outline:
            lat, lon, _ = frame.to_geodetic(n, e)
            items.append(_item(command, lat, lon, float(len(outline))))
    return items


class MissionServer:
    """Answers the mission protocol for one endpoint (``items`` = the fence's items)."""

    HANDLED = frozenset({"MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST",
                         "MISSION_COUNT", "MISSION_CLEAR_ALL"})

    def __init__(self, link: Link, items: list[dict[str, Any]]) -> None:
        self.link = link
        self.items = items

    def _list(self, mission_type: int) -> list[dict[str, Any]] | None:
        if mission_type == mc.MAV_MISSION_TYPE_FENCE:
            return self.items
        if mission_type in (mc.MAV_MISSION_TYPE_MISSION, mc.MAV_MISSION_TYPE_RALLY):
            return []
        return None

    def handle(self, msg: Message) -> None:
        """One of :data:`HANDLED`, already addressed to this vehicle."""
        mission_type = int(msg.get("mission_type", 0))
        if msg.name in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
            self._ack(msg, mc.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        items = self._list(mission_type)
        if msg.name == "MISSION_REQUEST_LIST":
            if items is None:
                self._ack(msg, mc.MAV_MISSION_UNSUPPORTED, mission_type)
                return
            self.link.send("MISSION_COUNT", target_system=msg.src_system,
                           target_component=msg.src_component, count=len(items),
                           mission_type=mission_type)
            return
        seq = int(msg["seq"])
        if items is None or not 0 <= seq < len(items):
            self._ack(msg, mc.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        item = dict(items[seq])
        name = "MISSION_ITEM_INT"
        if msg.name == "MISSION_REQUEST":  # the deprecated float form asks for MISSION_ITEM
            name = "MISSION_ITEM"
            item["x"] = from_deg_e7(item["x"])
            item["y"] = from_deg_e7(item["y"])
        self.link.send(name, target_system=msg.src_system, target_component=msg.src_component,
                       seq=seq, mission_type=mission_type, **item)

    def _ack(self, msg: Message, result: int, mission_type: int) -> None:
        self.link.send("MISSION_ACK", target_system=msg.src_system,
                       target_component=msg.src_component, type=result,
                       mission_type=mission_type)
