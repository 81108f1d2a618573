"""The last few seconds of UAV states on the autopilot clock."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from companion.maths.motion import along_turn
from companion.types import UAVState

__all__ = ["StateHistory", "StateSample"]


@dataclass(frozen=True, slots=True)
class StateSample:
    """A UAV state at autopilot time ``t_ms``, with its altitude above the origin."""

    t_ms: int
    state: UAVState
    altitude_m: float


class StateHistory:
    """Recent UAV states, to pair each radar measurement with the state at its time."""

    def __init__(self, span_ms: int = 10_000) -> None:
        self._span = span_ms
        self._items: deque[StateSample] = deque()

    def add(self, sample: StateSample) -> None:
        self._items.append(sample)
        while self._items and self._items[0].t_ms < sample.t_ms - self._span:
            self._items.popleft()

    @property
    def latest(self) -> StateSample | None:
        return self._items[-1] if self._items else None

    def at_or_before(self, t_us: int) -> StateSample | None:
        """The latest sample whose time is <= ``t_us`` (microseconds), or None."""
        for s in reversed(self._items):
            if s.t_ms * 1000 <= t_us:
                return s
        return None

    def between(self, t_us: int, max_span_s: float) -> UAVState | None:
        """The state at ``t_us`` on the turn joining the samples either side of it (at
        most ``max_span_s`` apart), or None without such a pair."""
        after = None
        for s in reversed(self._items):
            if s.t_ms * 1000 <= t_us:
                if after is None or (after.t_ms - s.t_ms) * 1e-3 > max_span_s:
                    return None
                return along_turn(s.state, after.state, (after.t_ms - s.t_ms) * 1e-3,
                                  t_us * 1e-6 - s.t_ms * 1e-3)
            after = s
        return None

    def clear(self) -> None:
        self._items.clear()
