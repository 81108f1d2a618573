"""The decision trigger's safety rules: after an autopilot clock restart no state of the
old clock is decided on and the new clock's first instant (0 ms) is; an overrun tells
the operator how many instants were lost."""

from __future__ import annotations

import logging

import pytest

from companion.stats import ServiceStats
from companion.types import UAVState
from companion.vehicle.history import StateSample
from companion.vehicle.trigger import DecisionTrigger

UAV = UAVState(0.0, 0.0, 20.0, 0.0)


def at(t_ms: int) -> StateSample:
    return StateSample(t_ms, UAV, 100.0)


async def test_after_a_restart_the_new_clocks_first_instant_is_decided() -> None:
    trig = DecisionTrigger(1000, ServiceStats(), lambda: 0.0)
    trig.offer(at(7000))
    assert (await trig.next()).t_ms == 7000
    trig.restart()
    trig.offer(at(0))  # the restarted autopilot's first state, stamped 0 ms
    assert (await trig.next()).t_ms == 0


async def test_a_restart_drops_the_old_clocks_state_without_counting_an_overrun() -> None:
    stats = ServiceStats()
    trig = DecisionTrigger(1000, stats, lambda: 0.0)
    trig.offer(at(7000))  # not taken yet: the decision would fly an old-clock state
    trig.restart()
    trig.offer(at(0))
    assert (await trig.next()).t_ms == 0
    assert stats.decisions_skipped == 0  # dropped by the restart, not lost to an overrun


async def test_an_overrun_warning_says_how_many_instants_were_skipped(
        caplog: pytest.LogCaptureFixture) -> None:
    stats = ServiceStats()
    trig = DecisionTrigger(1000, stats, lambda: 0.0)
    caplog.set_level(logging.WARNING, "companion.vehicle.trigger")
    trig.offer(at(0))
    trig.offer(at(1000))  # the decision of 0 ms never ran
    (warning,) = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert warning.startswith("decision overrun: 1 decision instants skipped")
