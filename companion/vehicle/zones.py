"""Zones in view by source and id: reported ones expire, fence zones stay."""

from __future__ import annotations

import logging
from collections.abc import Iterable

from companion.types import Zone

log = logging.getLogger(__name__)

__all__ = ["MAX_LIVE_ZONES", "ZoneBook"]

#: Reported zones (NO_FLY_ZONE, ADS-B) kept at once: bounds memory and decision time
#: under a flood of ids; the zone refreshed longest ago makes room for a new one.
MAX_LIVE_ZONES = 256


class ZoneBook:
    """Zones to avoid: live ones (reported, refreshed, expiring) and static ones (fence)."""

    def __init__(self, timeout_s: float) -> None:
        self._timeout = timeout_s
        self._live: dict[tuple[str, int], tuple[Zone, float]] = {}
        self._static: tuple[Zone, ...] = ()

    def put(self, source: str, key: int, zone: Zone, seen: float) -> bool:
        """Keep ``zone``; False when the book was full (``MAX_LIVE_ZONES``, a flood of
        ids) and the zone refreshed longest ago made room for it."""
        known = self._live.pop((source, key), None) is not None  # re-inserted: newest last
        room = known or len(self._live) < MAX_LIVE_ZONES
        if not room:
            del self._live[next(iter(self._live))]  # dict order = refresh order
        self._live[(source, key)] = (zone, seen)
        return room

    def drop(self, source: str, key: int) -> None:
        self._live.pop((source, key), None)

    def set_static(self, zones: Iterable[Zone]) -> None:
        self._static = tuple(zones)

    def clear_live(self) -> None:
        self._live.clear()

    def in_view(self, now: float) -> tuple[Zone, ...]:
        """Zones to avoid at autopilot time ``now`` (expired ones are forgotten)."""
        for k in [k for k, (_, seen) in self._live.items() if now - seen > self._timeout]:
            log.info("zone %s %d expired", *k)
            del self._live[k]
        live = [self._live[k][0] for k in sorted(self._live)]
        return (*live, *self._static)
