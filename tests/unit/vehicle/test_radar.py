"""The radar queue: the cadence that says a measurement is due, the wait for it, and the
UAV state each measurement is fused with."""

from __future__ import annotations

import asyncio
import math

import pytest

from companion.stats import ServiceStats
from companion.types import RadarMeasurement, UAVState
from companion.vehicle import RadarCadence, RadarQueue, StateHistory, StateSample
from companion.vehicle.radar import (
    MAX_PENDING_RADAR,
    MAX_STATE_BRACKET_S,
    MAX_STATE_GAP_S,
    RADAR_WAIT_WALL_S,
)

EAST = UAVState(0.0, 0.0, 20.0, math.pi / 2)  # 20 m/s east


def meas(t_us: int) -> RadarMeasurement:
    return RadarMeasurement(t_us * 1e-6, 100.0, 0.0)


def cadence(*stamps: int) -> RadarCadence:
    c = RadarCadence()
    for s in stamps:
        c.seen(s)
    return c


# -- RadarCadence ------------------------------------------------------------------------


def test_nothing_is_due_before_three_stamps_without_a_fallback_period() -> None:
    assert cadence().due(5_000_000) is None
    assert cadence(0, 1_000_000).due(2_000_000) is None
    assert cadence().newest is None


def test_before_three_stamps_the_fallback_period_stands_in() -> None:
    """Acquisition: the second and third reports are waited for on the decision period."""
    assert cadence().due(1_000_000, 1_000_000) is None  # no radar yet: nothing due
    assert cadence(0).due(1_000_000, 1_000_000) == 900_000
    assert cadence(0).due(800_000, 1_000_000) is None  # not a period yet
    assert cadence(0, 1_000_000).due(2_000_000, 1_000_000) == 1_900_000
    assert cadence(0, 1_000_000).due(3_000_000, 1_000_000) == 2_900_000  # one lost
    assert cadence(0).due(5_000_000, 1_000_000) is None  # silent past max_missing
    # From three stamps on, the radar's own period rules, not the fallback.
    assert cadence(0, 500_000, 1_000_000).due(1_500_000, 1_000_000) == 1_450_000


def test_the_next_stamp_is_due_one_period_on() -> None:
    c = cadence(0, 1_000_000, 2_000_000)
    assert c.newest == 2_000_000
    assert c.due(2_500_000) is None  # not a period yet
    assert c.due(2_900_000) == 3_000_000 - 100_000  # within a tenth of a period
    assert c.due(2_899_999) is None
    assert c.due(3_000_000) == 2_900_000
    assert c.due(4_000_000) == 3_900_000  # one missed: the second is due
    assert c.due(5_000_000) == 4_900_000  # three periods on: still due
    assert c.due(6_000_000) is None  # more misses: the radar is silent


def test_the_period_is_the_shortest_interval() -> None:
    c = cadence(0, 500_000, 2_500_000, 3_000_000)  # 2 s gap: a lost measurement
    assert c.due(3_500_000) == 3_450_000


def test_a_stamp_not_newer_is_ignored_and_clear_forgets() -> None:
    c = cadence(0, 1_000_000, 2_000_000, 1_500_000, 2_000_000)
    assert c.newest == 2_000_000 and c.due(3_000_000) == 2_900_000
    c.clear()
    assert c.newest is None and c.due(3_000_000) is None


def test_the_cadence_keeps_only_the_last_stamps() -> None:
    c = RadarCadence(keep=3)
    for s in (0, 100_000, 1_100_000, 2_100_000, 3_100_000):
        c.seen(s)
    assert c.due(4_100_000) == 4_000_000  # the 0.1 s interval is forgotten


def test_max_missing_bounds_the_due_window() -> None:
    c = RadarCadence(max_missing=1)
    for s in (0, 1_000_000, 2_000_000):
        c.seen(s)
    assert c.due(3_000_000) == 2_900_000
    assert c.due(4_000_000) is None


# -- RadarQueue.take ---------------------------------------------------------------------


def queue(*samples: StateSample) -> tuple[RadarQueue, StateHistory, ServiceStats]:
    history, stats = StateHistory(), ServiceStats()
    for s in samples:
        history.add(s)
    return RadarQueue(history, stats), history, stats


def test_take_pairs_each_measurement_with_the_state_carried_to_its_time() -> None:
    q, _, stats = queue(StateSample(1000, EAST, 100.0))
    q.add(1_400_000, meas(1_400_000))
    q.add(1_200_000, meas(1_200_000))
    q.add(2_500_000, meas(2_500_000))  # after the decision instant: stays
    fixes = q.take(2_000_000)
    assert [f.t_us for f in fixes] == [1_200_000, 1_400_000]  # oldest first
    assert fixes[0].uav.east == pytest.approx(20.0 * 0.2)
    assert fixes[1].uav.east == pytest.approx(20.0 * 0.4)
    assert fixes[1].measurement.time == pytest.approx(1.4)
    assert [f.t_us for f in q.take(3_000_000)] == []  # no state near 2.5 s
    assert stats.rejected["radar_no_recent_state"] == 1


def test_take_includes_a_measurement_at_the_instant() -> None:
    q, _, _ = queue(StateSample(1800, EAST, 100.0))
    q.add(2_000_000, meas(2_000_000))
    assert [f.t_us for f in q.take(2_000_000)] == [2_000_000]
    assert q.take(5_000_000) == []  # taken once


def test_a_gap_up_to_the_limit_is_carried_forward() -> None:
    q, _, _ = queue(StateSample(1000, EAST, 100.0))
    t = 1_000_000 + round(MAX_STATE_GAP_S * 1e6)
    q.add(t, meas(t))
    (fix,) = q.take(t)
    assert fix.uav.east == pytest.approx(20.0 * MAX_STATE_GAP_S)


def test_a_lost_position_is_bridged_along_the_turn_not_carried() -> None:
    """States at 1 s and 3 s (the one at 2 s lost) on a quarter turn left: the measurement
    at 2 s is fused with the state half-way round the turn, not the 1 s one carried 1 s
    straight on."""
    r = 40.0 / (math.pi / 2)  # 20 m/s for 2 s: a quarter circle of radius r
    north = UAVState(r, r, 20.0, 0.0)
    q, _, stats = queue(StateSample(1000, EAST, 100.0), StateSample(3000, north, 100.0))
    q.add(2_000_000, meas(2_000_000))
    (fix,) = q.take(3_000_000)
    half = math.pi / 4
    assert fix.uav.north == pytest.approx(r * (1 - math.cos(half)), abs=1e-6)
    assert fix.uav.east == pytest.approx(r * math.sin(half), abs=1e-6)
    assert fix.uav.course == pytest.approx(half)
    assert not stats.rejected["radar_no_recent_state"]


def test_no_state_within_the_bracket_rejects_the_measurement() -> None:
    span_ms = round(MAX_STATE_BRACKET_S * 1000)
    later = UAVState(0.0, 20.0 * (span_ms + 1) / 1000, 20.0, math.pi / 2)
    q, _, stats = queue(StateSample(0, EAST, 100.0), StateSample(span_ms + 1, later, 100.0))
    q.add(1_000_000, meas(1_000_000))
    assert q.take(span_ms * 1000) == []
    assert stats.rejected["radar_no_recent_state"] == 1


def test_a_bracket_of_exactly_the_limit_bridges() -> None:
    span_ms = round(MAX_STATE_BRACKET_S * 1000)
    later = UAVState(0.0, 20.0 * span_ms / 1000, 20.0, math.pi / 2)
    q, _, _ = queue(StateSample(0, EAST, 100.0), StateSample(span_ms, later, 100.0))
    q.add(1_000_000, meas(1_000_000))
    (fix,) = q.take(span_ms * 1000)
    assert fix.uav.east == pytest.approx(20.0, abs=1e-6)


def test_a_measurement_before_any_state_is_rejected() -> None:
    q, _, stats = queue(StateSample(2000, EAST, 100.0))
    q.add(1_000_000, meas(1_000_000))
    assert q.take(3_000_000) == []
    assert stats.rejected["radar_before_history"] == 1


def test_the_queue_is_bounded() -> None:
    q, _, stats = queue(StateSample(0, EAST, 100.0))
    for i in range(MAX_PENDING_RADAR + 1):
        q.add(i, meas(i))
    fixes = q.take(10_000_000)
    assert len(fixes) == MAX_PENDING_RADAR and fixes[0].t_us == 1
    assert stats.rejected["radar_overflow"] == 1


def test_a_restart_keeps_only_the_new_clock() -> None:
    q, _, _ = queue(StateSample(0, EAST, 100.0))
    for t in (100_000, 200_000, 300_000, 9_000_000):
        q.add(t, meas(t))
    q.restart(1_000_000)
    assert q.cadence.newest == 300_000
    assert q.cadence.due(400_000) == 390_000
    assert [f.t_us for f in q.take(10_000_000)] == [100_000, 200_000, 300_000]


# -- RadarQueue.await_due ----------------------------------------------------------------


def cadenced_queue() -> tuple[RadarQueue, StateHistory, ServiceStats]:
    q, history, stats = queue(StateSample(0, EAST, 100.0))
    for t in (0, 1_000_000, 2_000_000):
        q.add(t, meas(t))
    return q, history, stats


async def wait_while_it_arrives(q: RadarQueue, t_ms: int) -> int | None:
    """``await_due(t_ms)`` while the report stamped ``t_ms`` arrives 20 ms late; the
    newest stamp when the wait returned."""

    async def arrive() -> None:
        await asyncio.sleep(0.02)
        q.add(t_ms * 1000, meas(t_ms * 1000))

    arrival = asyncio.create_task(arrive())
    await q.await_due(t_ms, 1000)
    newest = q.cadence.newest
    await arrival
    return newest


async def test_a_due_measurement_is_waited_for() -> None:
    q, _, stats = cadenced_queue()
    assert await wait_while_it_arrives(q, 3000) == 3_000_000  # returned with it, not before
    assert stats.radar_waits_expired == 0


async def test_the_second_report_is_waited_for_on_the_decision_period() -> None:
    """Acquisition: one stamp known, the report at the next decision instant is due (the
    velocity depends on it); it arrives a little late on the link and is waited for."""
    q, _, stats = queue(StateSample(0, EAST, 100.0))
    q.add(0, meas(0))
    assert await wait_while_it_arrives(q, 1000) == 1_000_000
    assert stats.radar_waits_expired == 0


async def test_nothing_due_nothing_waited() -> None:
    q, _, stats = cadenced_queue()
    loop = asyncio.get_running_loop()
    start = loop.time()
    await q.await_due(2500, 1000)
    assert loop.time() - start < 0.05 and stats.radar_waits_expired == 0


async def test_the_wait_ends_at_the_wall_limit() -> None:
    q, _, stats = cadenced_queue()
    loop = asyncio.get_running_loop()
    start = loop.time()
    await q.await_due(3000, 1000)
    waited = loop.time() - start
    assert RADAR_WAIT_WALL_S * 0.9 <= waited < RADAR_WAIT_WALL_S + 1.0
    assert stats.radar_waits_expired == 1


async def test_the_wait_ends_when_positions_pass_a_fraction_of_the_period() -> None:
    q, history, stats = cadenced_queue()

    async def positions() -> None:
        for t_ms in (3050, 3100, 3150, 3200):
            await asyncio.sleep(0.01)
            history.add(StateSample(t_ms, EAST, 100.0))
            q.poke()

    feeder = asyncio.create_task(positions())
    loop = asyncio.get_running_loop()
    start = loop.time()
    await q.await_due(3000, 1000)
    waited = loop.time() - start
    await feeder
    assert waited < RADAR_WAIT_WALL_S * 0.8  # the 3.2 s position ended it
    assert stats.radar_waits_expired == 1
    assert history.latest is not None and history.latest.t_ms == 3200
