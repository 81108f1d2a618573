"""What the companion tells the sim, scored against the truth (the run summary's inputs).

Its policy from a ``STATUSTEXT`` ``"policy=<name>"`` (sent at start), decision times
from ``NAMED_VALUE_FLOAT`` ``"dec_time"`` (seconds), and target estimates from
``FOLLOW_TARGET``, compared with the truth at their timestamps.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

from companion.mavlink import constants as mc
from companion.mavlink.message import Message
from companion.mavlink.messages import follow_target_position
from sim_autopilot.world.world import World

__all__ = ["CompanionReports", "TruthHistory"]

#: Estimates remembered to recognise a duplicated datagram (they arrive within jitter).
RECENT_ESTIMATES = 16


class TruthHistory:
    """Target truth positions by time, to score estimates stamped in the past."""

    def __init__(self, horizon_s: float = 120.0) -> None:
        self._horizon = horizon_s
        self._times: deque[float] = deque()
        self._pos: deque[tuple[float, float]] = deque()

    def record(self, t: float, north: float, east: float) -> None:
        if self._times and t <= self._times[-1]:
            return
        self._times.append(t)
        self._pos.append((north, east))
        while self._times and self._times[0] < t - self._horizon:
            self._times.popleft()
            self._pos.popleft()

    def at(self, t: float) -> tuple[float, float] | None:
        """Linear interpolation at ``t``; None outside the recorded span."""
        times = self._times
        if not times or t < times[0] - 1e-6 or t > times[-1] + 1e-6:
            return None
        i = bisect.bisect_left(times, t - 1e-9)
        if i >= len(times):
            i = len(times) - 1
        if abs(times[i] - t) <= 1e-6 or i == 0:
            return self._pos[i]
        t0, t1 = times[i - 1], times[i]
        (n0, e0), (n1, e1) = self._pos[i - 1], self._pos[i]
        w = (t - t0) / (t1 - t0)
        return n0 + w * (n1 - n0), e0 + w * (e1 - e0)


class CompanionReports:
    """What the companion told the sim: policy, decision times, target estimates."""

    def __init__(self, world: World, truth: TruthHistory) -> None:
        self._world = world
        self._truth = truth
        self.policy: str | None = None
        self.estimates_received = 0
        self.estimates_unscored = 0
        self.estimates_repeated = 0  # the same decision's estimate again (a duplicate)
        self.info_gains: list[float] = []
        self._scored: deque[tuple[int, int, int]] = deque(maxlen=RECENT_ESTIMATES)

    def observe(self, msg: Message) -> None:
        if msg.name == "STATUSTEXT":
            text = str(msg.get("text", "")).strip()
            if text.startswith(mc.STATUSTEXT_POLICY_PREFIX):
                self.policy = text[len(mc.STATUSTEXT_POLICY_PREFIX):].strip() or None
        elif msg.name == "NAMED_VALUE_FLOAT":
            name, value = str(msg.get("name", "")), float(msg.get("value", math.nan))
            if not math.isfinite(value):
                return
            if name == mc.NAMED_VALUE_DECISION_TIME:
                self._world.metrics.decision_times.append(value)
            elif name == mc.NAMED_VALUE_INFO_GAIN:
                self.info_gains.append(value)
        elif msg.name == "FOLLOW_TARGET":
            self.estimates_received += 1
            self._score(msg)

    def _score(self, msg: Message) -> None:
        """Score one decision's estimate (docs/conventions.md, Metrics: each decision's once; a
        datagram the link duplicated, the same ``timestamp`` and position, is not scored
        again)."""
        try:
            t, north, east = follow_target_position(msg.fields, self._world.scenario.origin.frame)
            key = (int(msg.fields["timestamp"]), int(msg.fields["lat"]), int(msg.fields["lon"]))
        except (KeyError, TypeError, ValueError):
            self.estimates_unscored += 1
            return
        if key in self._scored:
            self.estimates_repeated += 1
            return
        truth = self._truth.at(t)
        if truth is None:
            self.estimates_unscored += 1
            return
        self._scored.append(key)
        metrics = self._world.metrics
        metrics.estimates.append((t, north, east))
        metrics.distance_errors.append(math.hypot(north - truth[0], east - truth[1]))
