"""The outbox: what the companion sends, and the held bank's speed-command retry."""

from __future__ import annotations

import math

import pytest

from companion.mavlink import constants as mc
from companion.mavlink.outbox import (
    SPEED_RETRIES,
    SPEED_RETRY_EVERY,
    STATUSTEXT_LEN,
    BankHold,
    Outbox,
)
from companion.testing.memory_link import MemoryLink


def outbox(fail: bool = False) -> tuple[Outbox, MemoryLink]:
    link = MemoryLink(fail=fail)
    return Outbox(link, lambda: (1, 1)), link


def hold(speed: tuple[float, float] | None = (18.0, 1.5), acks: int = 0) -> BankHold:
    return BankHold.of(0.3, 1234, 10.0, speed, acks)


# -- BankHold.speed_retry_due --------------------------------------------------------


def test_an_unacknowledged_speed_is_retried_every_nth_resend_up_to_the_limit() -> None:
    sp = hold()
    due = []
    for resends in range(1, 12):
        sp.resends = resends
        if sp.speed_retry_due(0):
            due.append(resends)
            sp.speed_retries += 1
    assert due == [SPEED_RETRY_EVERY * k for k in range(1, SPEED_RETRIES + 1)]
    assert (SPEED_RETRY_EVERY, SPEED_RETRIES) == (2, 3)


def test_an_acknowledged_speed_is_not_retried() -> None:
    sp = hold(acks=4)
    sp.resends = SPEED_RETRY_EVERY
    assert sp.speed_retry_due(4)
    assert not sp.speed_retry_due(5)  # an ACK arrived after the command was sent


def test_no_speed_no_retry() -> None:
    sp = hold(speed=None)
    sp.resends = SPEED_RETRY_EVERY
    assert not sp.speed_retry_due(0)


def test_the_last_retry_is_due_and_the_next_is_not() -> None:
    sp = hold()
    sp.resends = SPEED_RETRY_EVERY
    sp.speed_retries = SPEED_RETRIES - 1
    assert sp.speed_retry_due(0)
    sp.speed_retries = SPEED_RETRIES
    assert not sp.speed_retry_due(0)


def test_a_hold_starts_fresh() -> None:
    sp = BankHold.of(0.3, 1234, 10.0, (18.0, 1.5), 7)
    assert (sp.decided_at, sp.sent_at) == (10.0, 10.0)
    assert (sp.speed, sp.speed_acks) == ((18.0, 1.5), 7)
    assert (sp.speed_retries, sp.resends) == (0, 0)
    assert sp.fields["time_boot_ms"] == 1234
    w, x = sp.fields["q"][:2]
    assert 2.0 * math.atan2(x, w) == pytest.approx(0.3, abs=1e-6)


# -- Outbox -----------------------------------------------------------------------------


def test_a_send_failure_is_counted_never_raised() -> None:
    box, _ = outbox(fail=True)
    assert box.send("HEARTBEAT") is False
    box.statustext("x")
    box.change_speed(18.0, 1.0)
    assert box.failures == 3
    ok, link = outbox()
    assert ok.send("HEARTBEAT", type=1) is True
    assert ok.failures == 0 and link.sent == [("HEARTBEAT", {"type": 1})]


def test_commands_are_addressed_to_the_autopilot() -> None:
    link = MemoryLink()
    box = Outbox(link, lambda: (7, 9))
    box.attitude({"type_mask": 0xC6})
    assert link.sent == [("SET_ATTITUDE_TARGET",
                          {"target_system": 7, "target_component": 9, "type_mask": 0xC6})]


def test_the_speed_command_is_an_airspeed_with_a_positive_ramp() -> None:
    box, link = outbox()
    box.change_speed(18.5, -2.0)
    (name, f), = link.sent
    assert name == "COMMAND_INT"
    assert f["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED
    assert f["frame"] == mc.MAV_FRAME_GLOBAL
    assert (f["param1"], f["param2"], f["param3"], f["param4"]) == (0.0, 18.5, 2.0, 0.0)
    assert (f["current"], f["autocontinue"], f["x"], f["y"], f["z"]) == (0, 0, 0, 0, 0.0)
    assert (f["target_system"], f["target_component"]) == (1, 1)


def test_command_long_pads_its_parameters_to_seven() -> None:
    box, link = outbox()
    box.command_long(511, 33.0, 1e5)
    (name, f), = link.sent
    assert name == "COMMAND_LONG" and f["command"] == 511 and f["confirmation"] == 0
    assert [f[f"param{i}"] for i in range(1, 8)] == [33.0, 1e5, 0, 0, 0, 0, 0]


def test_statustext_is_cut_to_the_field() -> None:
    box, link = outbox()
    box.statustext("A" * 80, mc.MAV_SEVERITY_ERROR)
    (name, f), = link.sent
    assert name == "STATUSTEXT" and f["text"] == "A" * STATUSTEXT_LEN
    assert f["severity"] == mc.MAV_SEVERITY_ERROR and (f["id"], f["chunk_seq"]) == (0, 0)
    box.statustext("hi")
    assert link.sent[-1][1]["severity"] == mc.MAV_SEVERITY_INFO


@pytest.mark.parametrize("active, status", [(True, mc.MAV_STATE_ACTIVE),
                                            (False, mc.MAV_STATE_STANDBY)])
def test_the_heartbeat_says_whether_the_companion_commands(active: bool, status: int) -> None:
    box, link = outbox()
    box.heartbeat(active)
    (name, f), = link.sent
    assert name == "HEARTBEAT" and f["system_status"] == status
    assert f["type"] == mc.MAV_TYPE_ONBOARD_CONTROLLER
    assert f["autopilot"] == mc.MAV_AUTOPILOT_INVALID
    assert (f["base_mode"], f["custom_mode"], f["mavlink_version"]) == (0, 0, 3)
    assert "target_system" not in f


def test_a_non_finite_named_value_goes_as_zero() -> None:
    box, link = outbox()
    box.named_float("gain", math.nan, 5)
    box.named_float("dt", 0.25, 6)
    assert link.sent == [("NAMED_VALUE_FLOAT", {"time_boot_ms": 5, "name": "gain", "value": 0.0}),
                         ("NAMED_VALUE_FLOAT", {"time_boot_ms": 6, "name": "dt", "value": 0.25})]


def test_where_guided_change_speed_is_unsupported_speeds_go_as_do_change_speed() -> None:
    box, link = outbox()
    box.speed_by_do_change = True
    box.change_speed(23.5, 1.0)
    ((name, f),) = link.sent
    assert name == "COMMAND_LONG" and f["command"] == mc.MAV_CMD_DO_CHANGE_SPEED
    assert (f["param1"], f["param2"], f["param3"]) == (0.0, 23.5, -1.0)  # airspeed, throttle kept
