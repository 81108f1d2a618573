"""The fence, downloaded over the mission protocol (mission_type FENCE), as zones:
exclusion circles and polygons become no-fly zones with a danger band, inclusion
polygons and circles a fence the guidance keeps inside (:mod:`companion.zones.polygon`)."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Final

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.messages import FENCE_ZONE_BASE, fence_item_ned, fence_zone
from companion.stats import ServiceStats
from companion.types import Zone
from companion.zones import circle_boundary, polygon_zone

log = logging.getLogger(__name__)

__all__ = ["POLYGON_VERTEX_EXCLUSION", "POLYGON_VERTEX_INCLUSION", "UNSUPPORTED_NOTE",
           "FenceDownloader",
           "boundary_summary", "fence_zones"]

#: MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION (common.xml).
POLYGON_VERTEX_INCLUSION: Final = 5001
POLYGON_VERTEX_EXCLUSION: Final = 5002
#: The decision-log note when the autopilot cannot serve its fence by the mission protocol.
UNSUPPORTED_NOTE: Final = "fence download unsupported by the autopilot: FENCE_* circle only"


class FenceDownloader:
    """MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT per item ->
    MISSION_ITEM_INT -> MISSION_ACK. A request unanswered for ``retry_s`` is repeated
    up to ``retries`` times, then the download is abandoned (logged, retried at the
    next link appearance)."""

    def __init__(self, send: Callable[..., object], *, retry_s: float = 1.0,
                 retries: int = 3) -> None:
        self._send = send
        self._retry_s = retry_s
        self._retries = retries
        self.items: list[Mapping[str, Any]] | None = None  # the last complete download
        self._count = 0
        self._got: list[Mapping[str, Any]] = []
        self._active = False
        self._asked_at = -math.inf
        self._tries = 0
        self.refused: int | None = None  # the MAV_MISSION_RESULT of a refused download

    @property
    def active(self) -> bool:
        return self._active

    def start(self, now: float) -> None:
        self._active = True
        self._count = -1
        self._got = []
        self._tries = 0
        self._ask(now)

    def _ask(self, now: float) -> None:
        self._asked_at = now
        self._tries += 1
        if self._count < 0:
            self._send("MISSION_REQUEST_LIST", mission_type=mc.MAV_MISSION_TYPE_FENCE)
        else:
            self._send("MISSION_REQUEST_INT", seq=len(self._got),
                       mission_type=mc.MAV_MISSION_TYPE_FENCE)

    def on_count(self, fields: Mapping[str, Any], now: float) -> bool:
        """Take MISSION_COUNT; True when the (empty) download completed with it."""
        if not self._active or int(fields.get("mission_type", 0)) != mc.MAV_MISSION_TYPE_FENCE:
            return False
        self._count = int(fields["count"])
        self._tries = 0
        if self._count == 0:
            return self._finish()
        self._ask(now)
        return False

    def on_item(self, fields: Mapping[str, Any], now: float) -> bool:
        """Take MISSION_ITEM_INT; True when the download completed with it."""
        if (not self._active or self._count < 0
                or int(fields.get("mission_type", 0)) != mc.MAV_MISSION_TYPE_FENCE):
            return False
        if int(fields["seq"]) != len(self._got):
            return False  # a duplicate or out-of-order answer; the retry asks again
        self._got.append(dict(fields))
        self._tries = 0
        if len(self._got) == self._count:
            return self._finish()
        self._ask(now)
        return False

    def on_ack(self, fields: Mapping[str, Any]) -> str:
        """Take a MISSION_ACK during the download: a refusal ends it. Returns the
        decision-log note of a refusal, "" for anything else. ArduPlane before its
        mission-protocol fence (4.1: ``GCS_MAVLINK::handle_mission_request_list`` with no
        fence handler) answers MAV_MISSION_UNSUPPORTED with ``mission_type`` 0, not
        echoing FENCE (seen on the 4.1 SITL); the companion downloads nothing else, so a
        refusal of type FENCE or 0 while it waits is the answer to it."""
        kind = int(fields.get("mission_type", 0) or 0)
        if (not self._active or kind not in (mc.MAV_MISSION_TYPE_FENCE, 0)
                or int(fields["type"]) == mc.MAV_MISSION_ACCEPTED):
            return ""
        result = int(fields["type"])
        self._active = False
        self.refused = result
        if result == mc.MAV_MISSION_UNSUPPORTED:
            log.warning("fence download unsupported by the autopilot (MISSION_ACK "
                        "MAV_MISSION_UNSUPPORTED): no fence items; the FENCE_* circle "
                        "parameters still apply where it has them")
            return UNSUPPORTED_NOTE
        log.warning("fence download refused by the autopilot (MISSION_ACK result %d)", result)
        return f"fence download refused (MISSION_ACK result {result})"

    def _finish(self) -> bool:
        self._send("MISSION_ACK", type=mc.MAV_MISSION_ACCEPTED,
                   mission_type=mc.MAV_MISSION_TYPE_FENCE)
        self.items = list(self._got)
        self._active = False
        log.info("fence downloaded: %d items", len(self.items))
        return True

    def tick(self, now: float) -> None:
        """Repeat an unanswered request, or give up after the configured retries."""
        if not self._active or now - self._asked_at < self._retry_s:
            return
        if self._tries > self._retries:
            self._active = False
            log.warning("fence download abandoned (no answer from the autopilot)")
            return
        self._ask(now)


def _polygon(run: Sequence[Mapping[str, Any]], frame: LocalFrame, buffer_m: float) -> Zone:
    """A run of vertex items -> an exclusion polygon or an inclusion fence."""
    try:
        pts = [fence_item_ned(item, frame) for item in run]
        return polygon_zone(FENCE_ZONE_BASE + int(run[0]["seq"]), pts, buffer_m,
                            inclusion=int(run[0]["command"]) == POLYGON_VERTEX_INCLUSION)
    except ValueError as exc:
        if str(exc).startswith("fence_"):
            raise
        raise ValueError("fence_bad_polygon") from None


def _inclusion_circle(item: Mapping[str, Any], frame: LocalFrame, buffer_m: float) -> Zone:
    radius = float(item["param1"])
    if not (math.isfinite(radius) and 0.0 < radius <= 50_000.0):
        raise ValueError("fence_bad_radius")
    n, e = fence_item_ned(item, frame)
    return circle_boundary(FENCE_ZONE_BASE + int(item["seq"]), n, e, radius, buffer_m)


def fence_zones(items: Iterable[Mapping[str, Any]], frame: LocalFrame, buffer_m: float,
                stats: ServiceStats) -> list[Zone]:
    """The zones of a downloaded fence; a bad item (or polygon) is counted and skipped.

    - ``MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION`` (5004): a no-fly circle, danger radius
      ``buffer_m`` more (:func:`~companion.mavlink.messages.fence_zone`);
    - a run of ``param1`` items ``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION`` (5002), the
      vertices in order (``AC_PolyFence_loader``'s storage): a no-fly polygon, the danger
      zone the polygon grown by ``buffer_m``;
    - the same of ``_INCLUSION`` (5001), and ``MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION`` (5003,
      as its inscribed polygon): an inclusion fence, kept inside by ``buffer_m`` (the danger
      band) and the guidance margin;
    - anything else (the return point 5000, mission items) is ignored.
    """
    todo = list(items)
    zones: list[Zone] = []
    k = 0
    while k < len(todo):
        item = todo[k]
        try:
            command = int(item["command"])
            if command in (POLYGON_VERTEX_EXCLUSION, POLYGON_VERTEX_INCLUSION):
                count = int(float(item["param1"]))
                run = todo[k:k + max(count, 1)]
                k += max(count, 1)
                if count < 3 or len(run) < count or any(
                        int(x["command"]) != command or int(float(x["param1"])) != count
                        for x in run):
                    raise ValueError("fence_bad_polygon")
                zones.append(_polygon(run, frame, buffer_m))
                continue
            k += 1
            if command == mc.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION:
                zones.append(_inclusion_circle(item, frame, buffer_m))
                continue
            z = fence_zone(item, frame, buffer_m)
        except ValueError as exc:
            stats.reject(str(exc))
            continue
        except (KeyError, TypeError, OverflowError):
            stats.reject("fence_item_malformed")
            continue
        if z is not None:
            zones.append(z)
    return zones


#: The zone id of the FENCE_RADIUS circle about home.
RADIUS_FENCE_ID: Final = FENCE_ZONE_BASE - 1


def boundary_zones(items: Iterable[Mapping[str, Any]] | None, frame: LocalFrame,
                   buffer_m: float, stats: ServiceStats, radius: float | None,
                   home: tuple[float, float] | None) -> list[Zone]:
    """Every fence zone: the downloaded items (:func:`fence_zones`, none if not downloaded)
    and, with FENCE_RADIUS in force and home known (NED m), the circle about home as an
    inclusion fence with the danger band ``buffer_m``."""
    zones = fence_zones(items, frame, buffer_m, stats) if items is not None else []
    if radius is not None and home is not None and radius > buffer_m:
        zones.append(circle_boundary(RADIUS_FENCE_ID, home[0], home[1], radius, buffer_m))
    return zones


def boundary_summary(zones: Sequence[Zone]) -> str:
    """"2 exclusion circles, 1 exclusion polygon, 1 inclusion fence" for the log."""
    kinds = {"exclusion circle": 0, "exclusion polygon": 0, "inclusion fence": 0}
    for z in zones:
        kind = ("inclusion fence" if z.inclusion else
                "exclusion polygon" if z.kind == "polygon" else "exclusion circle")
        kinds[kind] += 1
    return ", ".join(f"{n} {k}{'s' if n != 1 else ''}" for k, n in kinds.items() if n) \
        or "no zones"
