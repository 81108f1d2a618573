"""The fence, downloaded over the mission protocol (mission_type FENCE), as zones."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.messages import fence_zone
from companion.stats import ServiceStats
from companion.types import Zone

log = logging.getLogger(__name__)

__all__ = ["FenceDownloader", "fence_zones"]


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


def fence_zones(items: Iterable[Mapping[str, Any]], frame: LocalFrame, buffer_m: float,
                stats: ServiceStats) -> list[Zone]:
    """The zones of a downloaded fence; a bad item is counted and skipped."""
    zones: list[Zone] = []
    for item in items:
        try:
            z = fence_zone(item, frame, buffer_m)
        except ValueError as exc:
            stats.reject(str(exc))
            continue
        except (KeyError, TypeError):
            stats.reject("fence_item_malformed")
            continue
        if z is not None:
            zones.append(z)
    return zones
