"""ArduPlane 4.1 to 4.6 as each serves the companion: both generations of limit names,
the notes of what was applied, the fence refused, broadcast ACKs, every mode named, and
DO_CHANGE_SPEED only on a change."""

from __future__ import annotations

import math

import pytest

from companion.mavlink import constants as mc
from companion.mavlink.autopilot_limits import (
    MAX_REQUESTS,
    REQUEST_EVERY_S,
    RESPONSE_DEFAULTS,
    UNKNOWN_NOTE,
    AutopilotLimits,
)
from companion.mavlink.fence import UNSUPPORTED_NOTE, FenceDownloader
from companion.mavlink.handlers import VehicleState, on_command_ack, on_mission_ack
from companion.mavlink.message import Message
from companion.mavlink.outbox import ACK_TIMEOUT_S, SPEED_QUANTUM_MPS, Outbox
from companion.stats import ServiceStats
from companion.testing.memory_link import MemoryLink
from companion.testing.site import PAPER_LIMITS as FIELD

V41 = {"ARSPD_FBW_MIN": 10.0, "ARSPD_FBW_MAX": 25.0, "LIM_ROLL_CD": 4500.0,
       "STALL_PREVENTION": 0.0}
V45 = {"AIRSPEED_MIN": 12.0, "AIRSPEED_MAX": 22.0, "ROLL_LIMIT_DEG": 30.0,
       "STALL_PREVENTION": 0.0}


def told(values: dict[str, float]) -> AutopilotLimits:
    lim = AutopilotLimits()
    for name, value in values.items():
        lim.on_value(name, value)
    return lim


# -- limits: both generations ------------------------------------------------------


def test_both_generations_are_asked_for() -> None:
    asked = set(AutopilotLimits().due(0.0))
    assert set(V41) | set(V45) | set(RESPONSE_DEFAULTS) <= asked


def test_the_41_names_apply_with_the_roll_limit_in_centidegrees() -> None:
    lim = told(V41)
    out = lim.intersect(FIELD)
    assert (out.speed_min, out.speed_max) == (max(FIELD.speed_min, 10.0), min(FIELD.speed_max,
                                                                              25.0))
    assert out.bank_max == pytest.approx(min(FIELD.bank_max, math.radians(45.0)))
    assert lim.clamp_airspeed(40.0) == 25.0
    assert "ARSPD_FBW_MIN" in lim.describe() and "LIM_ROLL_CD" in lim.describe()
    assert "roll 45 deg" in lim.describe()


def test_the_newer_names_win_when_both_answer() -> None:
    lim = told({**V41, **V45})
    assert (lim.airspeed_min, lim.airspeed_max, lim.roll_limit_deg) == (12.0, 22.0, 30.0)
    assert "AIRSPEED_MIN" in lim.describe()


def test_the_other_generation_is_not_asked_for_once_one_answered() -> None:
    lim = told({**V41, "Q_ENABLE": 0.0})
    assert not set(V45) & set(lim.missing())


def test_response_parameters_have_defaults_until_read() -> None:
    lim = AutopilotLimits()
    assert lim.roll_time_constant_s == RESPONSE_DEFAULTS["RLL2SRV_TCONST"]
    assert lim.loiter_radius_m == RESPONSE_DEFAULTS["WP_LOITER_RAD"]
    lim.on_value("WP_LOITER_RAD", -80.0)  # counter-clockwise: the radius is its magnitude
    lim.on_value("RLL2SRV_TCONST", 0.8)
    assert (lim.loiter_radius_m, lim.roll_time_constant_s) == (80.0, 0.8)


# -- limits: what is said ----------------------------------------------------------


def test_applied_once_and_again_only_on_a_change() -> None:
    lim = told(V41)
    assert lim.newly_applied() and lim.note.startswith("autopilot limits applied")
    assert not lim.newly_applied()
    lim.on_value("ARSPD_FBW_MAX", 28.0)
    assert lim.newly_applied() and "10-28 m/s" in lim.note
    assert len(lim.short()) <= 50


def test_not_applied_while_incomplete() -> None:
    lim = told({"ARSPD_FBW_MIN": 10.0, "Q_ENABLE": 0.0})
    assert not lim.newly_applied() and lim.note == ""


def test_unknown_once_the_requests_ran_out() -> None:
    lim = AutopilotLimits()
    t = 0.0
    while lim.due(t):
        assert not lim.gave_up(t)
        t += REQUEST_EVERY_S
    assert lim.requests == MAX_REQUESTS
    assert lim.gave_up(t) and lim.note == UNKNOWN_NOTE
    assert not lim.gave_up(t + 1.0)  # said once
    assert lim.intersect(FIELD) == FIELD


# -- the fence refused -------------------------------------------------------------


def test_an_unsupported_fence_download_is_said_so() -> None:
    link = MemoryLink()
    out = Outbox(link, lambda: (1, 1))
    fence, state = FenceDownloader(out.to_autopilot), VehicleState()
    fence.start(0.0)
    # ArduPlane 4.1 does not echo the mission type: 0 (MISSION), as its SITL answers
    ack = Message("MISSION_ACK", {"type": mc.MAV_MISSION_UNSUPPORTED, "mission_type": 0},
                  1, 1)
    on_mission_ack(ack, fence, state, out)
    assert not fence.active and state.notes == [UNSUPPORTED_NOTE]
    texts = [f["text"] for n, f in link.sent if n == "STATUSTEXT"]
    assert texts == ["fence download unsupported"]


def test_a_mission_ack_of_another_type_is_not_the_fences() -> None:
    out = Outbox(MemoryLink(), lambda: (1, 1))
    fence, state = FenceDownloader(out.to_autopilot), VehicleState()
    fence.start(0.0)
    ack = Message("MISSION_ACK", {"type": mc.MAV_MISSION_UNSUPPORTED,
                                  "mission_type": mc.MAV_MISSION_TYPE_RALLY}, 1, 1)
    on_mission_ack(ack, fence, state, out)
    assert fence.active and not state.notes


# -- broadcast ACKs ----------------------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def ack(command: int, result: int, target: tuple[int, int] = (0, 0)) -> Message:
    return Message("COMMAND_ACK", {"command": command, "result": result,
                                   "target_system": target[0],
                                   "target_component": target[1]}, 1, 1)


def test_a_broadcast_ack_is_ours_only_soon_after_we_sent_the_command() -> None:
    clock = Clock()
    out = Outbox(MemoryLink(), lambda: (1, 1), clock=clock)
    state, stats = VehicleState(), ServiceStats()
    on_command_ack(ack(mc.MAV_CMD_DO_CHANGE_SPEED, mc.MAV_RESULT_ACCEPTED), state, out, stats)
    assert state.speed_acks == 0 and stats.rejected["command_ack_not_ours"] == 1  # never sent
    out.speed_by_do_change = True
    out.change_speed(20.0, 1.0)
    clock.t += 0.5 * ACK_TIMEOUT_S
    on_command_ack(ack(mc.MAV_CMD_DO_CHANGE_SPEED, mc.MAV_RESULT_ACCEPTED), state, out, stats)
    assert state.speed_acks == 1
    clock.t += ACK_TIMEOUT_S  # long after: a ground station's
    on_command_ack(ack(mc.MAV_CMD_DO_CHANGE_SPEED, mc.MAV_RESULT_ACCEPTED), state, out, stats)
    assert state.speed_acks == 1 and stats.rejected["command_ack_not_ours"] == 2


def test_a_broadcast_unsupported_switches_to_do_change_speed() -> None:
    out = Outbox(MemoryLink(), lambda: (1, 1))
    state = VehicleState()
    out.change_speed(20.0, 1.0)
    on_command_ack(ack(mc.MAV_CMD_GUIDED_CHANGE_SPEED, mc.MAV_RESULT_UNSUPPORTED), state, out,
                   ServiceStats())
    assert out.speed_by_do_change


# -- DO_CHANGE_SPEED only on a change ----------------------------------------------


def speeds(link: MemoryLink) -> list[float]:
    return [f["param2"] for n, f in link.sent
            if n == "COMMAND_LONG" and f["command"] == mc.MAV_CMD_DO_CHANGE_SPEED]


def test_do_change_speed_goes_only_when_the_airspeed_moved() -> None:
    link = MemoryLink()
    out = Outbox(link, lambda: (1, 1))
    out.speed_by_do_change = True
    q = SPEED_QUANTUM_MPS
    for v in (20.0, 20.0 + 0.6 * q, 20.0 + 0.9 * q, 20.0 + 1.2 * q, 20.0 + 1.2 * q):
        out.change_speed(v, 1.0)
    assert speeds(link) == pytest.approx([20.0, 20.0 + 1.2 * q])
    out.change_speed(20.0 + 1.2 * q, 1.0, force=True)  # a retry
    out.forget_speed()  # a hand-over
    out.change_speed(20.0 + 1.2 * q, 1.0)
    assert len(speeds(link)) == 4


def test_guided_change_speed_still_goes_every_decision() -> None:
    link = MemoryLink()
    out = Outbox(link, lambda: (1, 1))
    for _ in range(3):
        out.change_speed(20.0, 1.0)
    assert sum(1 for n, f in link.sent if n == "COMMAND_INT"
               and f["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED) == 3


# -- modes ---------------------------------------------------------------------------


def test_every_arduplane_mode_is_named() -> None:
    assert set(mc.PLANE_MODE_NAMES) == set(range(26)) - {9}
    assert mc.PLANE_MODE_NAMES[13] == "TAKEOFF" and mc.PLANE_MODE_NAMES[25] == \
        "LOITER_ALT_QLAND"
