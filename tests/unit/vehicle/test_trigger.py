"""Decision instants: the first state reaching k*T triggers, a newer one replaces it."""

from __future__ import annotations

import logging

import pytest

from companion.stats import ServiceStats
from companion.types import UAVState
from companion.vehicle.history import StateSample
from companion.vehicle.trigger import OVERRUN_LOG_PERIOD_S, DecisionTrigger

UAV = UAVState(0.0, 0.0, 20.0, 0.0)


def s(t_ms: int) -> StateSample:
    return StateSample(t_ms, UAV, 100.0)


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


async def test_the_first_state_reaching_each_instant_triggers() -> None:
    stats = ServiceStats()
    trig = DecisionTrigger(1000, stats, Clock())
    trig.offer(s(0))
    assert (await trig.next()).t_ms == 0
    trig.offer(s(500))
    trig.offer(s(999))
    trig.offer(s(1000))
    trig.offer(s(1100))
    assert (await trig.next()).t_ms == 1000
    trig.offer(s(2250))
    assert (await trig.next()).t_ms == 2250
    trig.offer(s(2999))
    trig.offer(s(3000))
    assert (await trig.next()).t_ms == 3000
    assert stats.decisions_skipped == 0


async def test_a_newer_trigger_replaces_one_not_taken(caplog: pytest.LogCaptureFixture) -> None:
    stats, clock = ServiceStats(), Clock()
    trig = DecisionTrigger(1000, stats, clock)
    caplog.set_level(logging.WARNING, "companion.vehicle.trigger")
    trig.offer(s(0))
    trig.offer(s(1000))
    clock.now = OVERRUN_LOG_PERIOD_S - 1.0
    trig.offer(s(2000))  # not logged again yet
    assert (await trig.next()).t_ms == 2000
    assert stats.decisions_skipped == 2
    assert len([r for r in caplog.records if "overrun" in r.message]) == 1
    clock.now = OVERRUN_LOG_PERIOD_S
    trig.offer(s(3000))
    trig.offer(s(4000))
    assert len([r for r in caplog.records if "overrun" in r.message]) == 2


async def test_a_restart_counts_from_zero_and_drops_the_waiting() -> None:
    trig = DecisionTrigger(1000, ServiceStats(), Clock())
    trig.offer(s(5000))
    trig.restart()
    trig.offer(s(10))
    assert (await trig.next()).t_ms == 10
    assert trig.period_ms == 1000
