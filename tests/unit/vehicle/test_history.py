"""The state history: states between two samples follow the turn."""

from __future__ import annotations

import math

import pytest

from companion.types import UAVState
from companion.vehicle import StateHistory, StateSample


def test_state_between_two_samples_follows_the_turn() -> None:
    # A steady right turn at 20 m/s and 0.2 rad/s: the state 1 s in, from samples 2 s
    # apart, lies on the arc (not on the chord).
    v, w = 20.0, 0.2

    def at(t: float) -> UAVState:
        c = w * t
        return UAVState(v / w * math.sin(c), v / w * (1 - math.cos(c)), v, c)

    h = StateHistory()
    h.add(StateSample(0, at(0.0), 100.0))
    h.add(StateSample(2000, at(2.0), 100.0))
    mid = h.between(1_000_000, 3.0)
    assert mid is not None
    want = at(1.0)
    assert math.hypot(mid.north - want.north, mid.east - want.east) < 1e-6
    assert mid.course == pytest.approx(want.course)
    assert h.between(1_000_000, 1.5) is None  # the samples are too far apart
