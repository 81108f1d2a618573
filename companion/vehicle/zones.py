"""Zones in view by source and id: reported ones are kept while they can matter, fence
zones stay.

A reported zone (NO_FLY_ZONE, ADS-B) not refreshed for ``timeout_s`` is *unseen*: its
centre is predicted from its last velocity (:meth:`~companion.types.Zone.centre_at`)
and its boundaries grow by ``growth_mps`` per second since its last report, the error
a constant-velocity prediction accrues when the reported velocity is off by that much.
It is dropped only once it is out of reach (:class:`ZoneReach`), when the sensor says
it is inactive, or by its source's own rule (ADS-B outside the vertical band).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

from companion.types import Zone

log = logging.getLogger(__name__)

__all__ = ["MAX_LIVE_ZONES", "ZoneBook", "ZoneReach", "grown_zone"]

#: Reported zones (NO_FLY_ZONE, ADS-B) kept at once: bounds memory and decision time
#: under a flood of ids; the zone refreshed longest ago makes room for a new one.
MAX_LIVE_ZONES = 256


@dataclass(frozen=True, slots=True)
class ZoneReach:
    """How far an unseen zone can still matter: within the obstacle sensor's range
    ``sensor_range_m`` (r^D, measured to the centre as the planner does) of anywhere
    the aircraft can be within ``window_s`` (the planning window (H+1) T) at
    ``aircraft_speed_mps`` (the vehicle's speed_max), the zone moving its own distance
    in that window besides."""

    sensor_range_m: float
    aircraft_speed_mps: float
    window_s: float

    def limit(self, zone_speed_mps: float) -> float:
        """The centre distance beyond which a zone moving at ``zone_speed_mps`` is out
        of reach: r^D + (speed_max + zone speed) (H+1) T."""
        return self.sensor_range_m + (self.aircraft_speed_mps + zone_speed_mps) * self.window_s


#: No drop for distance (a book without a planning window, e.g. in tests of expiry).
EVERYWHERE = ZoneReach(math.inf, 0.0, 0.0)


def grown_zone(zone: Zone, margin: float) -> Zone:
    """``zone`` with its boundaries pushed ``margin`` m outwards, as each shape grows by
    a margin (:meth:`companion.zones.base.ZoneShape.grown`): a circle's radii; an
    ellipse's semi-major axes, its axis ratio that of the grown danger ellipse (both
    semi-axes + ``margin``, :meth:`companion.zones.ellipse.Ellipse.grown`), so the
    no-fly ellipse grows at least ``ratio * margin`` across; a polygon's danger offset
    (``r_danger - r_nofly``; its no-fly polygon is its vertices and stays)."""
    if margin <= 0.0:
        return zone
    if zone.kind == "polygon":
        return replace(zone, r_danger=zone.r_danger + margin)
    ratio = zone.minor_ratio
    if zone.kind == "ellipse":
        ratio = (zone.r_danger * zone.minor_ratio + margin) / (zone.r_danger + margin)
    return replace(zone, r_nofly=zone.r_nofly + margin, r_danger=zone.r_danger + margin,
                   minor_ratio=ratio)


@dataclass(slots=True)
class _Entry:
    zone: Zone
    seen: float  # autopilot time of the last report
    unseen: bool = False  # "unseen (predicted)" logged since that report


class ZoneBook:
    """Zones to avoid: live ones (reported; refreshed, else predicted and grown, until
    out of reach) and static ones (fence)."""

    def __init__(self, timeout_s: float, growth_mps: float = 0.0,
                 reach: ZoneReach = EVERYWHERE) -> None:
        self._timeout = timeout_s
        self._growth = growth_mps
        self._reach = reach
        self._live: dict[tuple[str, int], _Entry] = {}
        self._static: tuple[Zone, ...] = ()

    def put(self, source: str, key: int, zone: Zone, seen: float) -> bool:
        """Keep ``zone``; False when the book was full (``MAX_LIVE_ZONES``, a flood of
        ids) and the zone refreshed longest ago made room for it."""
        known = self._live.pop((source, key), None) is not None  # re-inserted: newest last
        room = known or len(self._live) < MAX_LIVE_ZONES
        if not room:
            del self._live[next(iter(self._live))]  # dict order = refresh order
        self._live[(source, key)] = _Entry(zone, seen)
        return room

    def drop(self, source: str, key: int, why: str = "reported inactive") -> None:
        """Forget a zone on its source's word (logged when it was kept)."""
        if self._live.pop((source, key), None) is not None:
            log.info("zone %s %d dropped: %s", source, key, why)

    def set_static(self, zones: Iterable[Zone]) -> None:
        self._static = tuple(zones)

    def clear_live(self) -> None:
        self._live.clear()

    def in_view(self, now: float, position: tuple[float, float]) -> tuple[Zone, ...]:
        """Zones to avoid at autopilot time ``now`` with the aircraft at ``position``
        (north, east): fresh ones as reported; unseen ones predicted to ``now`` and grown
        by ``growth_mps`` times the time since their report; those out of reach dropped."""
        live: list[tuple[tuple[str, int], Zone]] = []
        for k, entry in list(self._live.items()):
            age = now - entry.seen
            if age <= self._timeout:
                live.append((k, entry.zone))
                continue
            zone = entry.zone
            c = zone.centre_at(now)
            dist = math.hypot(float(c[0]) - position[0], float(c[1]) - position[1])
            limit = self._reach.limit(math.hypot(zone.vel_north, zone.vel_east) + self._growth)
            if dist > limit:
                log.info("zone %s %d dropped: out of reach (%.0f m > %.0f m, unseen %.1f s)",
                         *k, dist, limit, age)
                del self._live[k]
                continue
            if not entry.unseen:
                entry.unseen = True
                log.info("zone %s %d unseen (predicted): no report for %.1f s, growing "
                         "%.2f m/s", *k, age, self._growth)
            predicted = replace(zone, north=float(c[0]), east=float(c[1]), time=now)
            live.append((k, grown_zone(predicted, self._growth * age)))
        live.sort(key=lambda kz: kz[0])
        return (*(z for _, z in live), *self._static)
