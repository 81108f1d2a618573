"""Decision instants on the autopilot clock: which UAV state triggers the next decision."""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable

from companion.stats import ServiceStats
from companion.vehicle.history import StateSample

log = logging.getLogger(__name__)

__all__ = ["DecisionTrigger"]

OVERRUN_LOG_PERIOD_S = 10.0


class DecisionTrigger:
    """The first state whose time reaches the next instant k*T triggers a decision.

    One trigger waits at a time: a newer one replaces a trigger not yet taken (the
    decision runs on the newest state, not a stale one), and the replaced instant is
    counted as skipped (decisions slower than T).
    """

    def __init__(self, period_ms: int, stats: ServiceStats, clock: Callable[[], float]) -> None:
        self.period_ms = period_ms
        self._stats = stats
        self._clock = clock
        self._next_ms = 0
        self._queue: asyncio.Queue[StateSample] = asyncio.Queue(maxsize=1)
        self._overrun_logged = -math.inf

    def offer(self, sample: StateSample) -> None:
        """A new UAV state: trigger a decision if it reaches the next instant."""
        if sample.t_ms < self._next_ms:
            return
        self._next_ms = (sample.t_ms // self.period_ms + 1) * self.period_ms
        if self._queue.full():
            self._queue.get_nowait()
            self._stats.decisions_skipped += 1
            now = self._clock()
            if now - self._overrun_logged >= OVERRUN_LOG_PERIOD_S:
                self._overrun_logged = now
                log.warning("decision overrun: %d decision instants skipped so far "
                            "(decisions slower than T)", self._stats.decisions_skipped)
        self._queue.put_nowait(sample)

    def restart(self) -> None:
        """The autopilot clock restarted: instants count again from 0, nothing waits."""
        self._next_ms = 0
        while not self._queue.empty():
            self._queue.get_nowait()

    async def next(self) -> StateSample:
        return await self._queue.get()
