"""A GPS beacon on the target: its settings, its clock, and its position fixes.

A beacon (a phone, a tracker, another ArduPilot vehicle) reports the target's own GNSS
position, stamped on its own boot clock. :class:`BeaconClock` places each report on
the autopilot clock the decisions run on, and :class:`BeaconQueue` keeps the fixes
until the decision that fuses them (:meth:`companion.estimation.RadarTargetTracker.
update_position`). Nothing here knows MAVLink (that is :mod:`companion.mavlink.beacon`).

**Latency compensation.** The beacon's clock and the autopilot's are unrelated (two
boot clocks), so the offset between them is measured from arrival times on the
receiver's clock, the way ArduPilot relates an offboard timestamp to its own
(``JitterCorrection::correct_offboard_timestamp_msec()``,
``libraries/AP_RTC/JitterCorrection.cpp``): the smallest ``arrival - stamp`` over a
sliding window is the clock offset plus the smallest link delay, since no message
arrives before it is sent; jitter only adds to it. Taking it for both the beacon's
messages and the autopilot's positions, a fix is stamped

    t_fix = stamp_beacon + min(arrival - stamp_beacon) - min(arrival - stamp_autopilot)

on the autopilot clock (the first minimum as of the report's arrival, the second as of
the autopilot position that arrived nearest to it: :class:`BeaconQueue`). Its error is
the beacon's smallest delay minus the autopilot's (the beacon's own radio hop when it
is relayed by the autopilot; a few tens of ms on a telemetry radio, i.e. under a metre
along track at 15 m/s), plus the 1 ms resolution of the stamps; link jitter does not
enter. The window
(:data:`OFFSET_WINDOW_S`) bounds the drift between the two crystals (20 ppm: 0.6 ms
over the window). A stamp that would place a fix more than :data:`CLOCK_JUMP_S`
before its arrival means a clock restarted: the estimator starts again.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from companion.types import FloatArray, one_of, section
from companion.vehicle.fixes import PositionFix

__all__ = ["CLOCK_JUMP_S", "OFFSET_WINDOW_S", "TARGET_SOURCES", "BeaconClock", "BeaconQueue",
           "BeaconReport", "ClockOffset", "TargetSection", "fix_covariance"]

#: ``target.source``: where target fixes come from.
TARGET_SOURCES = ("radar", "beacon")
#: Seconds of arrivals over which the smallest ``arrival - stamp`` is taken.
OFFSET_WINDOW_S = 30.0
#: A stamp this far (s) behind the current offset is a restarted clock.
CLOCK_JUMP_S = 2.0
MAX_PENDING_FIXES = 1000
AUTOPILOT_HISTORY = 256  # autopilot arrivals kept to place beacon reports by


@section
class TargetSection:
    """Where target fixes come from: the radar, or also a GPS beacon on the target."""

    source: str = Field(default="radar", description="`radar`: radar measurements only. "
                        "`beacon`: also the target's own GNSS position, sent as "
                        "GLOBAL_POSITION_INT or FOLLOW_TARGET by system "
                        "`beacon_system_id` (as ArduPilot's Follow mode takes it); radar "
                        "measurements still arriving are fused into the same belief.")
    beacon_system_id: int | None = Field(default=None, ge=1, le=255, validate_default=True,
                                         description="MAVLink "
                                         "system id of the beacon (FOLL_SYSID in Follow "
                                         "mode). Needed with `source: beacon`; never the "
                                         "vehicle's own.")
    beacon_component: int | None = Field(default=None, ge=0, le=255, description="The "
                                         "beacon's component id; `null`: any.")
    beacon_std_m: float = Field(default=5.0, gt=0, le=1000, description="m, std of the "
                                "beacon's position in north and in east (GLOBAL_POSITION_INT "
                                "carries no accuracy).")
    beacon_declared_cov: bool = Field(default=False, description="Take a FOLLOW_TARGET's "
                                      "`position_cov[0:2]` as the north and east variances "
                                      "(m^2, as this companion sends them) when positive. "
                                      "Off: ArduPilot's own senders fill it with 1.0 "
                                      "placeholders.")

    _source = one_of("source", TARGET_SOURCES, "source")

    @field_validator("beacon_system_id")
    @classmethod
    def _needs_sysid(cls, v: int | None, info: ValidationInfo) -> int | None:
        if v is None and info.data.get("source") == "beacon":
            raise ValueError("source: beacon needs beacon_system_id")
        return v

    @property
    def beacon(self) -> bool:
        return self.source == "beacon"


class ClockOffset:
    """The smallest ``arrival - stamp`` (s) over the last :data:`OFFSET_WINDOW_S` of
    arrivals (a monotonic deque: O(1) amortised per sample)."""

    def __init__(self, window_s: float = OFFSET_WINDOW_S) -> None:
        self.window_s = window_s
        self._mins: deque[tuple[float, float]] = deque()  # (arrival, offset), offsets rising

    def add(self, stamp_s: float, arrival_s: float) -> float:
        off = arrival_s - stamp_s
        while self._mins and self._mins[-1][1] >= off:
            self._mins.pop()
        self._mins.append((arrival_s, off))
        while arrival_s - self._mins[0][0] > self.window_s:
            self._mins.popleft()
        return self._mins[0][1]

    @property
    def value(self) -> float | None:
        return self._mins[0][1] if self._mins else None

    def clear(self) -> None:
        self._mins.clear()


@dataclass(slots=True)
class BeaconClock:
    """Places beacon stamps on the autopilot clock (see the module docstring)."""

    beacon: ClockOffset = field(default_factory=ClockOffset)
    autopilot: ClockOffset = field(default_factory=ClockOffset)
    restarts: int = 0
    #: (arrival, the autopilot's offset then) of the last autopilot positions.
    history: deque[tuple[float, float]] = field(
        default_factory=lambda: deque(maxlen=AUTOPILOT_HISTORY))

    def on_autopilot(self, stamp_ms: int, arrival_s: float) -> None:
        """An autopilot position stamped ``stamp_ms`` arrived at ``arrival_s``."""
        self.history.append((arrival_s, self.autopilot.add(stamp_ms * 1e-3, arrival_s)))

    def restart_autopilot(self) -> None:
        self.autopilot.clear()
        self.history.clear()

    def autopilot_offset(self, arrival_s: float) -> float | None:
        """The autopilot's offset as it stood at the autopilot position that arrived
        nearest to ``arrival_s`` (before or after it); None before the first one."""
        h = self.history
        if not h:
            return None
        i = bisect.bisect_left(h, (arrival_s, -math.inf))
        near = [h[j] for j in (i - 1, i) if 0 <= j < len(h)]
        return min(near, key=lambda e: abs(e[0] - arrival_s))[1]

    def receiver_time(self, stamp_ms: int, arrival_s: float) -> float:
        """When a beacon report stamped ``stamp_ms`` (its clock) that arrived at
        ``arrival_s`` was sent, on the receiver's clock: ``stamp + min(arrival - stamp)``."""
        stamp_s = stamp_ms * 1e-3
        current = self.beacon.value
        if current is not None and (arrival_s - stamp_s) - current > CLOCK_JUMP_S:
            self.beacon.clear()  # the beacon rebooted: its clock went back
            self.restarts += 1
        return stamp_s + self.beacon.add(stamp_s, arrival_s)

    def autopilot_us(self, receiver_s: float, arrival_s: float) -> int | None:
        """A receiver time on the autopilot clock (us), with the autopilot offset of
        :meth:`autopilot_offset` at ``arrival_s``; on the stamps' 1 ms grid (float noise
        cannot push a fix past the instant it was taken at); None without an offset."""
        off_a = self.autopilot_offset(arrival_s)
        return None if off_a is None else round((receiver_s - off_a) * 1e3) * 1000

    def stamp(self, stamp_ms: int, arrival_s: float) -> int | None:
        """The autopilot time (us) of a report, with the offsets known now."""
        return self.autopilot_us(self.receiver_time(stamp_ms, arrival_s), arrival_s)


@dataclass(frozen=True, slots=True)
class BeaconReport:
    """A fix not yet placed on the autopilot clock: its send time and its arrival on
    the receiver's clock."""

    receiver_s: float
    arrival_s: float
    position: FloatArray
    cov: FloatArray


class BeaconQueue:
    """Beacon reports awaiting fusion. Each is placed on the autopilot clock when it is
    taken, with the autopilot offset of the position that arrived nearest to it, before
    or after: the same as the latest one's on a real link, and what a sim running
    faster than the receiver's clock needs (lockstep relays the beacon's report just
    before the autopilot position of the same instant; a sped-up free run between
    positions whose offsets drift by the speed-up)."""

    def __init__(self) -> None:
        self._pending: list[BeaconReport] = []
        self.overflows = 0

    def add(self, report: BeaconReport) -> None:
        if len(self._pending) >= MAX_PENDING_FIXES:
            self._pending.pop(0)
            self.overflows += 1
        self._pending.append(report)

    def take(self, t_us: int, clock: BeaconClock) -> list[PositionFix]:
        """Remove the reports taken up to ``t_us`` (autopilot clock), oldest first, as
        fixes; with no autopilot clock yet they wait."""
        placed = [(clock.autopilot_us(r.receiver_s, r.arrival_s), r) for r in self._pending]
        due = sorted(((t, r) for t, r in placed if t is not None and t <= t_us),
                     key=lambda p: p[0])
        self._pending = [r for t, r in placed if t is None or t > t_us]
        return [PositionFix(t, r.position, r.cov) for t, r in due]

    def clear(self) -> None:
        self._pending.clear()


def fix_covariance(std_m: float, declared: tuple[float, float] | None = None) -> FloatArray:
    """The 2x2 covariance of a fix: the declared north/east variances when given and
    positive and finite, else ``std_m`` squared on both axes."""
    if declared is not None and all(math.isfinite(v) and v > 0.0 for v in declared):
        return np.diag([float(declared[0]), float(declared[1])])
    return np.eye(2) * std_m * std_m
