"""Radar measurements awaiting fusion, each paired with the UAV state at its own time
(and, for a slant range, with the UAV's height above the target's ground then)."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

from companion.maths.motion import carry
from companion.stats import ServiceStats
from companion.types import RadarMeasurement, UAVState
from companion.vehicle.history import StateHistory

__all__ = ["RadarCadence", "RadarFix", "RadarQueue"]

#: How far (s) a radar measurement may be ahead of the UAV state it is fused with;
#: the state is carried forward in a straight line over the gap.
MAX_STATE_GAP_S = 0.5
#: Past that gap, a measurement between two states at most this far apart (s) is
#: fused with the state interpolated along the turn joining them (a lost position).
MAX_STATE_BRACKET_S = 3.0
#: A decision waits for the radar measurement due at its instant for at most this
#: fraction of T of autopilot time (seen in the positions still arriving), or
#: RADAR_WAIT_WALL_S of wall time.
RADAR_WAIT_FRACTION = 0.2
RADAR_WAIT_WALL_S = 0.25
MAX_PENDING_RADAR = 1000


@dataclass(frozen=True, slots=True)
class RadarFix:
    """A measurement stamped ``t_us`` on the autopilot clock, and the UAV state then."""

    t_us: int
    measurement: RadarMeasurement
    uav: UAVState


class RadarCadence:
    """When the next radar measurement is due, from the stamps seen so far.

    The period is the shortest interval between the last few distinct stamps (a lost
    measurement only lengthens an interval); until three stamps are known, the caller's
    ``fallback_us`` (the decision period) stands in for it, so that the first reports,
    the ones acquisition depends on most, are waited for too. A measurement is *due* at
    instant ``t`` when one to three periods have passed since the newest stamp: the
    radar is running but its report for this instant has not arrived (late on the link,
    or lost). After more misses than that the radar is taken as silent: nothing is due.
    Before any stamp nothing is due (no radar yet, or a GPS beacon instead).
    """

    def __init__(self, keep: int = 8, max_missing: int = 3) -> None:
        self._stamps: deque[int] = deque(maxlen=keep)
        self._max_missing = max_missing

    def seen(self, t_us: int) -> None:
        if not self._stamps or t_us > self._stamps[-1]:
            self._stamps.append(t_us)

    def clear(self) -> None:
        self._stamps.clear()

    @property
    def newest(self) -> int | None:
        return self._stamps[-1] if self._stamps else None

    def due(self, t_us: int, fallback_us: int | None = None) -> int | None:
        """The stamp expected at or before ``t_us`` and not seen yet, or None."""
        s = self._stamps
        if len(s) >= 3:
            period = min(b - a for a, b in itertools.pairwise(s))
        elif s and fallback_us is not None:
            period = fallback_us
        else:
            return None
        if period <= 0:
            return None
        tol = period // 10
        n = (t_us - s[-1] + tol) // period
        if not 1 <= n <= self._max_missing:
            return None
        return s[-1] + n * period - tol


def _ground_unknown() -> float | None:
    return None


class RadarQueue:
    """Pending measurements, their cadence, and the wait for one that is due.

    ``ground_altitude`` gives the altitude of the target's ground on the datum of the
    history's ``altitude_m`` (None: not known yet, the default). A slant measurement is
    taken with the UAV's height above that ground (``RadarMeasurement.height``; NaN if
    the ground is unknown, and the tracker then rejects it rather than guess).
    """

    def __init__(self, history: StateHistory, stats: ServiceStats,
                 ground_altitude: Callable[[], float | None] = _ground_unknown) -> None:
        self._history = history
        self._stats = stats
        self._ground_altitude = ground_altitude
        self._pending: list[tuple[int, RadarMeasurement]] = []
        self.cadence = RadarCadence()
        self._news = asyncio.Event()  # set on every measurement and position taken

    def add(self, t_us: int, measurement: RadarMeasurement) -> None:
        if len(self._pending) >= MAX_PENDING_RADAR:
            self._pending.pop(0)
            self._stats.reject("radar_overflow")
        self._pending.append((t_us, measurement))
        self.cadence.seen(t_us)
        self._news.set()

    def poke(self) -> None:
        """A new UAV state arrived: a waiting decision looks at the clock again."""
        self._news.set()

    def restart(self, cut_us: int) -> None:
        """The autopilot clock restarted: keep only what is stamped on the new clock."""
        self._pending = [p for p in self._pending if p[0] < cut_us]
        self.cadence.clear()
        for t_us, _ in self._pending:
            self.cadence.seen(t_us)

    def take(self, t_us: int) -> list[RadarFix]:
        """Remove the measurements up to ``t_us``, oldest first, each paired with the UAV
        state at its time: the state latest at/before it carried forward (gap <=
        MAX_STATE_GAP_S), else the state on the turn joining the states either side (a
        position was lost). A measurement with no such state is rejected and counted.
        A slant measurement gets the height of that latest sample above the ground."""
        due = sorted((p for p in self._pending if p[0] <= t_us), key=lambda p: p[0])
        self._pending = [p for p in self._pending if p[0] > t_us]
        fixes = []
        for m_us, meas in due:
            sample = self._history.at_or_before(m_us)
            if sample is None:
                self._stats.reject("radar_before_history")
                continue
            gap = (m_us - sample.t_ms * 1000) * 1e-6
            uav = (carry(sample.state, gap) if gap <= MAX_STATE_GAP_S
                   else self._history.between(m_us, MAX_STATE_BRACKET_S))
            if uav is None:
                self._stats.reject("radar_no_recent_state")
                continue
            if meas.slant:
                ground = self._ground_altitude()
                height = math.nan if ground is None else sample.altitude_m - ground
                meas = replace(meas, height=height)
            fixes.append(RadarFix(m_us, meas, uav))
        return fixes

    async def await_due(self, t_ms: int, period_ms: int) -> None:
        """Before deciding at ``t_ms``: wait for a measurement the cadence says is due
        then but not here yet, for at most RADAR_WAIT_FRACTION of the decision period of
        autopilot time or RADAR_WAIT_WALL_S of wall time. Reordering on the link then
        costs a little latency instead of a measurement per decision."""
        expected = self.cadence.due(t_ms * 1000, period_ms * 1000)
        if expected is None:
            return
        until_ms = t_ms + RADAR_WAIT_FRACTION * period_ms
        loop = asyncio.get_running_loop()
        deadline = loop.time() + RADAR_WAIT_WALL_S
        while (self.cadence.newest or 0) < expected:
            latest = self._history.latest
            left = deadline - loop.time()
            if left <= 0 or (latest is not None and latest.t_ms >= until_ms):
                self._stats.radar_waits_expired += 1
                return
            self._news.clear()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._news.wait(), left)
