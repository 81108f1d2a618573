"""Pairing radar measurements with the UAV state (companion/vehicle/radar.py, history.py):
a measurement refused for want of a state costs only itself; a measurement repeated by
the link does not break the queue; a fix exactly at a state's time uses that state; a
slant range gets the UAV's height above the target's ground; the wait for a due
measurement ends on the measurement or a fifth of a period of autopilot time later, and
is not started before one is due."""

from __future__ import annotations

import asyncio
import math

import pytest

from companion.maths.motion import along_turn
from companion.stats import ServiceStats
from companion.types import RadarMeasurement, UAVState
from companion.vehicle.history import StateHistory, StateSample
from companion.vehicle.radar import RadarQueue

EAST = UAVState(0.0, 0.0, 20.0, math.pi / 2)


def meas(t_s: float, *, slant: bool = False) -> RadarMeasurement:
    return RadarMeasurement(t_s, 100.0, 0.0, slant=slant)


def state_at(t_ms: int, heading: float = math.pi / 2) -> StateSample:
    return StateSample(t_ms, UAVState(0.0, 20.0 * t_ms * 1e-3, 20.0, heading), 120.0)


def queue(*samples: StateSample, ground: float | None = None
          ) -> tuple[RadarQueue, StateHistory, ServiceStats]:
    history, stats = StateHistory(), ServiceStats()
    for s in samples:
        history.add(s)
    return RadarQueue(history, stats, lambda: ground), history, stats


def test_a_measurement_without_a_state_costs_only_itself() -> None:
    q, _, stats = queue(state_at(1000), state_at(8800))
    q.add(500_000, meas(0.5))  # before the first state
    q.add(1_100_000, meas(1.1))  # fine: 0.1 s after a state
    q.add(5_000_000, meas(5.0))  # 4 s after a state, 7.8 s between two: no state
    q.add(8_900_000, meas(8.9))
    assert [f.t_us for f in q.take(9_000_000)] == [1_100_000, 8_900_000]
    assert stats.rejected["radar_before_history"] == 1
    assert stats.rejected["radar_no_recent_state"] == 1


def test_a_measurement_repeated_by_the_link_does_not_break_the_queue() -> None:
    q, _, _ = queue(state_at(1000))
    q.add(1_000_000, meas(1.0))
    q.add(1_000_000, meas(1.0))  # the same datagram twice
    assert [f.t_us for f in q.take(1_000_000)] == [1_000_000, 1_000_000]


def test_a_fix_at_a_states_time_uses_that_state() -> None:
    history = StateHistory()
    history.add(state_at(0))
    history.add(state_at(1000, heading=0.0))  # it turned north
    history.add(state_at(2000, heading=0.0))
    got = history.at_or_before(1_000_000)
    assert got is not None and got.t_ms == 1000
    bridged = history.between(1_000_000, 3.0)
    assert bridged is not None
    assert (bridged.east, bridged.course) == pytest.approx((20.0, 0.0), abs=1e-9)


def test_a_lost_position_is_bridged_at_the_measurements_own_time() -> None:
    history = StateHistory()
    history.add(state_at(1000))
    history.add(state_at(3000))  # 2 s gap, straight east at 20 m/s
    uav = history.between(2_000_000, 3.0)
    assert uav is not None and uav.east == pytest.approx(40.0, abs=1e-6)


def test_the_bracket_is_the_pair_either_side_of_the_measurement() -> None:
    """Straight east until 100 s, then a turn north: a fix just after 100 s lies on the
    turn, not on the straight 99-100 s pair carried on."""
    turned = StateSample(101_000, UAVState(10.0, 2010.0, 20.0, 0.0), 120.0)
    history = StateHistory()
    for s in (state_at(99_000), state_at(100_000), turned):
        history.add(s)
    on_turn = along_turn(state_at(100_000).state, turned.state, 1.0, 0.05)
    uav = history.between(100_050_000, 3.0)
    assert uav is not None
    assert (uav.north, uav.east, uav.course) == pytest.approx(
        (on_turn.north, on_turn.east, on_turn.course), abs=1e-9)


def test_a_restart_drops_the_radar_stamped_at_the_cut() -> None:
    """The cut is the old clock's last stamp that counts as out of order (ClockOrder)."""
    q, _, _ = queue(state_at(1000), state_at(5000))
    q.add(1_000_000, meas(1.0))  # on the new clock
    q.add(5_000_000, meas(5.0))  # at the cut: the old clock's
    q.restart(5_000_000)
    assert [f.t_us for f in q.take(10_000_000)] == [1_000_000]


def test_the_history_keeps_its_whole_span() -> None:
    history = StateHistory(span_ms=2000)
    for t_ms in (0, 1000, 2000):
        history.add(state_at(t_ms))
    got = history.at_or_before(0)
    assert got is not None and got.t_ms == 0  # exactly span old: still there
    history.add(state_at(2001))
    assert history.at_or_before(0) is None


def test_a_slant_range_gets_the_height_above_the_targets_ground() -> None:
    q, _, _ = queue(state_at(1000), ground=20.0)
    q.add(1_000_000, meas(1.0, slant=True))
    q.add(1_000_000, meas(1.0))  # a horizontal range: no height needed
    slant, flat = q.take(1_000_000)
    assert slant.measurement.height == 100.0  # 120 m above the origin, ground at 20 m
    assert math.isnan(flat.measurement.height)
    q2, _, _ = queue(state_at(1000))  # the ground not known yet
    q2.add(1_000_000, meas(1.0, slant=True))
    (unknown,) = q2.take(1_000_000)
    assert math.isnan(unknown.measurement.height)


def cadenced(now_ms: int) -> tuple[RadarQueue, StateHistory, ServiceStats]:
    """A queue that has seen the radar at 97, 98 and 99 s (the next is due at 100 s),
    the newest UAV state at ``now_ms``."""
    history, stats = StateHistory(), ServiceStats()
    history.add(state_at(now_ms))
    q = RadarQueue(history, stats)
    for t_s in (97, 98, 99):
        q.add(t_s * 1_000_000, meas(float(t_s)))
    q.take(99_000_000)
    return q, history, stats


async def test_no_wait_before_a_measurement_is_due() -> None:
    q, _, stats = cadenced(99_850)
    await q.await_due(99_850, 1000)  # 100 s - tolerance 0.1 s is not reached yet
    assert stats.radar_waits_expired == 0


async def test_the_wait_ends_when_the_due_measurement_arrives() -> None:
    q, _, stats = cadenced(100_000)
    waiting = asyncio.ensure_future(q.await_due(100_000, 1000))
    await asyncio.sleep(0)
    q.add(99_900_000, meas(99.9))  # stamped at the due stamp (100 s - tolerance)
    await waiting
    assert stats.radar_waits_expired == 0


async def test_the_wait_ends_a_fifth_of_a_period_of_autopilot_time_later() -> None:
    q, history, stats = cadenced(100_000)
    waiting = asyncio.ensure_future(q.await_due(100_000, 1000))
    await asyncio.sleep(0)
    history.add(state_at(100_100))  # 0.1 T later: still waiting
    q.poke()
    for _ in range(20):  # let the waiting task look at the clock again
        await asyncio.sleep(0)
    assert not waiting.done()
    history.add(state_at(100_200))  # 0.2 T: given up
    q.poke()
    await waiting
    assert stats.radar_waits_expired == 1
    history.add(state_at(101_200))
    await q.await_due(101_000, 1000)  # the next instant: 101 s due, positions past 101.2
    assert stats.radar_waits_expired == 2  # every expired wait counted
