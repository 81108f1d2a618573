"""Clock order: the next state, a late packet, or a restarted autopilot clock."""

from __future__ import annotations

from companion.types import UAVState
from companion.vehicle.clock import CLOCK_RESET_CONFIRM, CLOCK_RESET_MS, ClockOrder, Restart
from companion.vehicle.history import StateSample

UAV = UAVState(0.0, 0.0, 20.0, 0.0)


def s(t_ms: int) -> StateSample:
    return StateSample(t_ms, UAV, 100.0)


def test_a_newer_state_is_the_next() -> None:
    c = ClockOrder()
    assert c.judge(s(0), None) is None
    assert c.judge(s(101), s(100)) is None


def test_a_repeat_or_a_little_late_state_is_out_of_order() -> None:
    c = ClockOrder()
    last = s(10_000)
    assert c.judge(s(10_000), last) == "position_out_of_order"
    assert c.judge(s(10_000 - CLOCK_RESET_MS), last) == "position_out_of_order"


def test_a_restart_needs_confirming_positions_rising() -> None:
    assert CLOCK_RESET_CONFIRM == 3
    c = ClockOrder()
    last = s(60_000)
    assert c.judge(s(100), last) == "position_clock_back"
    assert c.judge(s(100), last) == "position_clock_back"  # a duplicate does not count
    assert c.judge(s(200), last) == "position_clock_back"
    got = c.judge(s(300), last)
    assert isinstance(got, Restart) and [x.t_ms for x in got.samples] == [100, 200, 300]
    assert c.judge(s(400), last) == "position_clock_back"  # a new sequence begins


def test_late_packets_between_are_not_a_restart() -> None:
    c = ClockOrder()
    last = s(60_000)
    c.judge(s(100), last)
    c.judge(s(200), last)
    assert c.judge(s(60_100), last) is None  # the clock goes on: forget them
    assert c.judge(s(300), s(60_100)) == "position_clock_back"
    assert c.judge(s(400), s(60_100)) == "position_clock_back"


def test_a_jump_back_or_a_big_jump_in_the_sequence_restarts_it() -> None:
    c = ClockOrder()
    last = s(60_000)
    c.judge(s(5000), last)
    c.judge(s(4000), last)  # back: the sequence restarts at 4000
    c.judge(s(4000 + CLOCK_RESET_MS + 1), last)  # too far on: restarts again
    assert c.judge(s(4000 + CLOCK_RESET_MS + 2), last) == "position_clock_back"
    got = c.judge(s(4000 + CLOCK_RESET_MS + 3), last)
    assert isinstance(got, Restart) and got.samples[0].t_ms == 4000 + CLOCK_RESET_MS + 1


def test_a_step_of_exactly_the_limit_continues_the_sequence() -> None:
    c = ClockOrder()
    last = s(60_000)
    c.judge(s(100), last)
    c.judge(s(100 + CLOCK_RESET_MS), last)
    got = c.judge(s(100 + 2 * CLOCK_RESET_MS), last)
    assert isinstance(got, Restart) and len(got.samples) == 3
