"""Stream requests lost on the link go again (companion/mavlink/streams.py and its use in
companion/mavlink/vehicle.py): a stream short of the rate asked, judged on autopilot
time, is asked for again; one at the rate is not; one the autopilot never produces is
given up after MAX_ASKS requests."""

from __future__ import annotations

import logging
from collections import deque
from typing import Any

import pytest

from companion.config import FieldConfig
from companion.mavlink import constants as mc
from companion.mavlink.message import Message
from companion.mavlink.messages import global_position_int
from companion.mavlink.streams import MAX_ASKS, WINDOW_S, StreamWatch
from companion.mavlink.vehicle import MavlinkVehicle
from companion.stats import ServiceStats
from companion.testing.fake_autopilot import heartbeat_fields
from companion.testing.memory_link import MemoryLink
from companion.testing.site import ALT, FRAME
from companion.types import UAVState

RATE = 10.0
WAIT = 3.0  # start_wait_s: wall seconds before a stream that never started is asked again


def feed(watch: StreamWatch, name: str, t0: float, t1: float, hz: float,
         keep: float = 1.0) -> None:
    """Arrivals at ``hz`` on [t0, t1) of autopilot time, every ``1/keep``-th one kept."""
    n, kept = 0, 0.0
    while t0 + n / hz < t1 - 1e-9:
        kept += keep
        if kept >= 1.0 - 1e-9:
            kept -= 1.0
            watch.seen(name, t0 + n / hz)
        n += 1


def new_watch(*names: str) -> StreamWatch:
    w = StreamWatch(names or ("GLOBAL_POSITION_INT",), RATE, WAIT)
    w.asked(names or ("GLOBAL_POSITION_INT",), 0.0, 0.0, fresh=True)
    return w


def test_a_stream_at_the_autopilots_default_rate_is_asked_for_again() -> None:
    w = new_watch()
    feed(w, "GLOBAL_POSITION_INT", 0.0, WINDOW_S, 4.0)  # SITL's default 4 Hz
    assert w.due(WINDOW_S - 0.25, 0.5) == []  # not a whole window since the request yet
    assert w.due(WINDOW_S, 0.6) == ["GLOBAL_POSITION_INT"]


@pytest.mark.parametrize("keep", [1.0, 0.7, 0.55])
def test_a_stream_at_the_rate_asked_is_not_asked_again_even_through_loss(keep: float) -> None:
    w = new_watch()
    feed(w, "GLOBAL_POSITION_INT", 0.0, 3 * WINDOW_S, RATE, keep)
    for k in range(30):
        assert w.due(WINDOW_S + 0.2 * k, 1.0 + 0.2 * k) == []


def test_a_stream_that_never_started_is_asked_again_after_the_wall_wait() -> None:
    w = new_watch("GLOBAL_POSITION_INT", "WIND")
    feed(w, "GLOBAL_POSITION_INT", 0.0, WINDOW_S, RATE)
    assert w.due(WINDOW_S, WAIT - 0.1) == []
    assert w.due(WINDOW_S, WAIT) == ["WIND"]


def test_a_stream_the_autopilot_cannot_produce_is_given_up_after_max_asks() -> None:
    w = new_watch("WIND")
    wall = 0.0
    asks = 1
    while True:
        wall += WAIT
        due = w.due(None, wall)
        if not due:
            break
        assert due == ["WIND"]
        w.asked(due, None, wall)
        asks += 1
    assert asks == MAX_ASKS
    assert w.due(None, wall + 100.0) == []  # given up for good ...
    w.asked(["WIND"], None, wall + 100.0, fresh=True)  # ... until a new connection
    assert w.due(None, wall + 100.0 + WAIT) == ["WIND"]


def test_a_stream_at_the_rate_gets_its_own_asks_if_it_falls_short_later() -> None:
    w = new_watch()
    t = 0.0
    for _ in range(MAX_ASKS - 1):  # short four times, asked again four times
        feed(w, "GLOBAL_POSITION_INT", t, t + WINDOW_S, 4.0)
        t += WINDOW_S
        assert w.due(t, t) == ["GLOBAL_POSITION_INT"]
        w.asked(["GLOBAL_POSITION_INT"], t, t)
    feed(w, "GLOBAL_POSITION_INT", t, t + WINDOW_S, RATE)  # the request took
    t += WINDOW_S
    assert w.due(t, t) == []
    feed(w, "GLOBAL_POSITION_INT", t, t + WINDOW_S, 2.0)  # a later drop in rate
    t += WINDOW_S
    assert w.due(t, t) == ["GLOBAL_POSITION_INT"]


def test_arrivals_before_the_request_do_not_count() -> None:
    w = new_watch()
    feed(w, "GLOBAL_POSITION_INT", 0.0, WINDOW_S, RATE)
    w.asked(["GLOBAL_POSITION_INT"], WINDOW_S, 1.0)
    feed(w, "GLOBAL_POSITION_INT", WINDOW_S, 2 * WINDOW_S, 2.0)
    assert w.due(2 * WINDOW_S, 2.0) == ["GLOBAL_POSITION_INT"]


def test_each_stream_is_judged_on_its_own() -> None:
    """One stream given up, one within its first window, one short, one never started:
    only the short and the unstarted ones are due, whatever their order."""
    names = ("ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD", "WIND")
    w = StreamWatch(names, RATE, WAIT)
    w.asked(names, 0.0, 0.0, fresh=True)
    for _ in range(MAX_ASKS - 1):
        w.asked(["ATTITUDE"], 0.0, 0.0)  # ATTITUDE at its last ask
    w.asked(["VFR_HUD"], WINDOW_S - 1.0, 0.0)  # asked again a second before the end
    feed(w, "ATTITUDE", 0.0, WINDOW_S, 1.0)
    feed(w, "VFR_HUD", WINDOW_S - 1.0, WINDOW_S, 1.0)
    feed(w, "GLOBAL_POSITION_INT", 0.0, WINDOW_S, 4.0)
    assert w.due(WINDOW_S, WAIT) == ["GLOBAL_POSITION_INT", "WIND"]  # ATTITUDE given up
    assert w.due(WINDOW_S, WAIT) == ["GLOBAL_POSITION_INT", "WIND"]  # ... and stays so


def test_a_stream_waiting_to_start_does_not_hold_up_the_others() -> None:
    names = ("ATTITUDE", "GLOBAL_POSITION_INT")
    w = StreamWatch(names, RATE, WAIT)
    w.asked(names, 0.0, 0.0, fresh=True)
    w.asked(["ATTITUDE"], None, WAIT - 1.0)  # asked again a second ago, nothing yet
    feed(w, "GLOBAL_POSITION_INT", 0.0, WINDOW_S, 4.0)
    assert w.due(WINDOW_S, WAIT) == ["GLOBAL_POSITION_INT"]


def test_the_rate_is_judged_at_exactly_half_over_exactly_the_window() -> None:
    threshold = round(0.5 * RATE * WINDOW_S)  # arrivals needed over a window
    at = new_watch()
    for k in range(threshold):  # exactly the threshold, the first at the window's edge
        at.seen("GLOBAL_POSITION_INT", WINDOW_S * k / threshold)
    assert at.due(WINDOW_S, 1.0) == ["GLOBAL_POSITION_INT"]  # the edge one is out
    at = new_watch()
    for k in range(threshold):
        at.seen("GLOBAL_POSITION_INT", WINDOW_S * (k + 0.5) / threshold)
    assert at.due(WINDOW_S, 1.0) == []  # exactly half the rate: enough
    below = new_watch()
    for k in range(threshold - 1):
        below.seen("GLOBAL_POSITION_INT", WINDOW_S * (k + 0.5) / threshold)
    assert below.due(WINDOW_S, 1.0) == ["GLOBAL_POSITION_INT"]


def test_arrivals_older_than_a_window_are_forgotten_at_the_edge() -> None:
    w = new_watch()
    w.seen("GLOBAL_POSITION_INT", 0.0)
    w.seen("GLOBAL_POSITION_INT", WINDOW_S)  # 0.0 is a whole window older: dropped
    assert w._streams["GLOBAL_POSITION_INT"].arrivals == deque([WINDOW_S])


def test_giving_up_is_logged_once_with_the_rate_found(caplog: pytest.LogCaptureFixture) -> None:
    w = new_watch()
    t = 0.0
    with caplog.at_level(logging.INFO, logger="companion.mavlink.vehicle"):
        for _ in range(MAX_ASKS + 3):
            feed(w, "GLOBAL_POSITION_INT", t, t + WINDOW_S, 4.0)
            t += WINDOW_S
            due = w.due(t, t)
            if due:
                w.asked(due, t, t)
    records = [r.getMessage() for r in caplog.records]
    assert records == [f"autopilot streams GLOBAL_POSITION_INT at 4.0 Hz after {MAX_ASKS} "
                       f"requests for 10 Hz"]


def test_a_later_shortfall_gets_the_full_max_asks_again() -> None:
    w = new_watch()
    t = 0.0
    for _ in range(MAX_ASKS - 1):
        feed(w, "GLOBAL_POSITION_INT", t, t + WINDOW_S, 4.0)
        t += WINDOW_S
        w.asked(w.due(t, t), t, t)
    feed(w, "GLOBAL_POSITION_INT", t, t + WINDOW_S, RATE)  # at the rate
    t += WINDOW_S
    assert w.due(t, t) == []
    asks = 0
    while True:
        feed(w, "GLOBAL_POSITION_INT", t, t + WINDOW_S, 4.0)
        t += WINDOW_S
        due = w.due(t, t)
        if not due:
            break
        w.asked(due, t, t)
        asks += 1
    assert asks == MAX_ASKS - 1  # the fresh count starts at 1, as after a request


# -- on the vehicle port ----------------------------------------------------------------


def autopilot(name: str, fields: dict[str, Any]) -> Message:
    return Message(name, fields, src_system=1, src_component=1)


def position(t_ms: int) -> Message:
    return autopilot("GLOBAL_POSITION_INT",
                     global_position_int(UAVState(-200.0, -100.0, 20.0, 1.5), FRAME, t_ms, ALT))


class Vehicle:
    """A MAVLink vehicle port on explicit wall time; its autopilot at system 1."""

    def __init__(self) -> None:
        self.now = 100.0
        self.link = MemoryLink()
        self.v = MavlinkVehicle(FieldConfig(), self.link, ServiceStats(), clock=lambda: self.now)
        self.v.dispatch(autopilot("HEARTBEAT", heartbeat_fields()))

    def interval_requests(self) -> list[int]:
        return [int(f["param1"]) for name, f in self.sent()
                if name == "COMMAND_LONG" and f["command"] == mc.MAV_CMD_SET_MESSAGE_INTERVAL]

    def sent(self) -> list[tuple[str, dict[str, Any]]]:
        return list(self.link.sent)

    def fly(self, seconds: float, gpi_hz: float, t0_ms: int, **others: float) -> int:
        """Autopilot streams for ``seconds`` (positions at ``gpi_hz``, ``others`` by name
        at their Hz, stamped on the position's clock), the watchdog's re-requests every
        0.2 s of wall time as at 1x; returns the autopilot time reached (ms)."""
        t_ms = t0_ms
        step_ms = 50
        end = t0_ms + round(seconds * 1000)
        while t_ms < end:
            t_ms += step_ms
            self.now += step_ms * 1e-3
            if t_ms % round(1000 / gpi_hz) < step_ms:
                self.v.dispatch(position(t_ms))
            for name, hz in others.items():
                if t_ms % round(1000 / hz) < step_ms:
                    self.v.dispatch(autopilot(name, stream_fields(name, t_ms)))
            if t_ms % 200 < step_ms:
                self.v._re_request_streams(self.now)
        return t_ms


def stream_fields(name: str, t_ms: int) -> dict[str, Any]:
    if name == "WIND":
        return {"direction": 0.0, "speed": 0.0, "speed_z": 0.0}
    if name == "ATTITUDE":
        return {"time_boot_ms": t_ms, "roll": 0.0, "pitch": 0.0, "yaw": 0.0,
                "rollspeed": 0.0, "pitchspeed": 0.0, "yawspeed": 0.0}
    return {"airspeed": 20.0, "groundspeed": 20.0, "heading": 90, "throttle": 50,
            "alt": 600.0, "climb": 0.0}


def test_the_port_asks_again_for_a_position_stream_left_at_the_default_rate() -> None:
    rig = Vehicle()
    first = rig.interval_requests()
    assert first.count(mc.MSG_ID_GLOBAL_POSITION_INT) == 1  # on connecting
    rig.link.sent.clear()
    rig.fly(2 * WINDOW_S, 4.0, 0, ATTITUDE=10.0, VFR_HUD=10.0, WIND=10.0)
    again = rig.interval_requests()
    assert again.count(mc.MSG_ID_GLOBAL_POSITION_INT) >= 1
    assert set(again) == {mc.MSG_ID_GLOBAL_POSITION_INT}  # the others came at the rate
    assert rig.v.stats.stream_requests_repeated == len(again)


def test_the_port_leaves_streams_at_the_rate_alone() -> None:
    rig = Vehicle()
    rig.link.sent.clear()
    rig.fly(4 * WINDOW_S, 10.0, 0, ATTITUDE=10.0, VFR_HUD=10.0, WIND=10.0)
    assert rig.interval_requests() == []
    assert rig.v.stats.stream_requests_repeated == 0


def test_the_port_asks_again_for_home_until_it_comes() -> None:
    rig = Vehicle()
    rig.link.sent.clear()
    rig.fly(2.0 * FieldConfig().mavlink.link_timeout_s + 0.5, 10.0, 0, ATTITUDE=10.0,
            VFR_HUD=10.0, WIND=10.0)
    homes = [f for name, f in rig.sent() if name == "COMMAND_LONG"
             and f["command"] == mc.MAV_CMD_REQUEST_MESSAGE
             and int(f["param1"]) == mc.MSG_ID_HOME_POSITION]
    assert len(homes) == 2
