"""The wire oracle: commands decoded from the frames, judged against what the autopilot
reported (companion/testing/wire_limits.py and the fuzz harness's CommandChecker)."""

from __future__ import annotations

import math

import pytest

from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.message import Message
from companion.mavlink.messages import attitude_target_fields, change_speed_params
from companion.testing.harness import CommandChecker, make_config
from companion.testing.site import COMPANION_COMP, SYS
from companion.testing.wire_limits import (
    SOAK_PARAMS,
    AutopilotReport,
    judge_attitude,
    judge_commands,
    judge_speed,
)

REPORT = AutopilotReport(roll_limit_deg=30.0, airspeed_min=14.0, airspeed_max=26.0,
                         stall_prevention=False)


def attitude(bank_deg: float) -> Message:
    return Message("SET_ATTITUDE_TARGET", attitude_target_fields(math.radians(bank_deg), 0),
                   SYS, COMPANION_COMP)


def speed(airspeed: float) -> Message:
    p1, p2, p3 = change_speed_params(airspeed, 1.0)
    return Message("COMMAND_INT", {"command": mc.MAV_CMD_GUIDED_CHANGE_SPEED, "param1": p1,
                                   "param2": p2, "param3": p3}, SYS, COMPANION_COMP)


def test_the_roll_of_the_quaternion_is_judged_against_roll_limit() -> None:
    assert judge_attitude(attitude(29.9).fields, REPORT, 14.0) == ""
    assert judge_attitude(attitude(-30.0).fields, REPORT, 14.0) == ""
    assert "beyond the autopilot's 30.000" in judge_attitude(attitude(-31.0).fields, REPORT,
                                                             14.0)


def test_stall_prevention_caps_the_bank_at_the_slowest_airspeed() -> None:
    """update_load_factor(): 25 deg at AIRSPEED_MIN; acos((14/20)^2) = 60.7 deg at 20 m/s."""
    stall = AutopilotReport(70.0, 14.0, 26.0, True)
    assert stall.stall_bank_deg(14.0) == 25.0
    assert stall.stall_bank_deg(20.0) == pytest.approx(math.degrees(math.acos(0.49)))
    assert judge_attitude(attitude(26.0).fields, stall, 12.0)  # 12 < AIRSPEED_MIN: 25 deg
    assert judge_attitude(attitude(55.0).fields, stall, 20.0) == ""
    assert judge_attitude(attitude(62.0).fields, stall, 20.0)


def test_the_airspeed_on_the_wire_is_judged_against_airspeed_min_max() -> None:
    assert judge_speed(speed(14.0).fields, REPORT) == ""
    assert judge_speed(speed(26.0).fields, REPORT) == ""
    assert "outside the autopilot's 14..26" in judge_speed(speed(27.0).fields, REPORT)
    assert judge_speed(speed(13.0).fields, REPORT)
    assert judge_speed(speed(math.nan).fields, REPORT)


def test_a_capture_is_judged_command_by_command() -> None:
    sent = [(1.0, attitude(20.0)), (2.0, speed(30.0)), (3.0, attitude(40.0))]
    assert judge_commands(sent, REPORT, 14.0) == [
        "t=2.00: airspeed 30.0 outside the autopilot's 14..26",
        "t=3.00: bank 40.000 deg beyond the autopilot's 30.000 deg"]


def test_a_report_needs_every_limit() -> None:
    assert AutopilotReport.of({"ROLL_LIMIT_DEG": 30.0}) is None
    assert AutopilotReport.of(SOAK_PARAMS) == REPORT


def _checker_told(params: dict[str, float]) -> tuple[CommandChecker, Codec]:
    checker = CommandChecker(make_config())
    for name, value in params.items():
        checker.observe(Message("PARAM_VALUE", {"param_id": name, "param_value": value},
                                SYS, mc.MAV_COMP_ID_AUTOPILOT1))
    checker.autopilot_guided = True
    return checker, Codec(SYS, COMPANION_COMP)


def test_the_fuzz_checker_flags_a_bank_within_the_field_limit_but_beyond_the_autopilots(
        ) -> None:
    checker, codec = _checker_told(SOAK_PARAMS)
    wire = codec.encode("SET_ATTITUDE_TARGET",
                        {**attitude_target_fields(math.radians(33.0), 0),
                         "target_system": SYS, "target_component": mc.MAV_COMP_ID_AUTOPILOT1})
    checker.check_frame(wire)
    assert checker.violations == ["bank 33.000 deg beyond the autopilot's 30.000 deg"]


def test_the_fuzz_checker_flags_an_airspeed_the_autopilot_refuses() -> None:
    checker, codec = _checker_told(SOAK_PARAMS)
    p1, p2, p3 = change_speed_params(28.0, 1.0)  # within the field's 12..30
    wire = codec.encode("COMMAND_INT", {"target_system": SYS,
                                        "target_component": mc.MAV_COMP_ID_AUTOPILOT1,
                                        "frame": 0, "command": mc.MAV_CMD_GUIDED_CHANGE_SPEED,
                                        "current": 0, "autocontinue": 0, "param1": p1,
                                        "param2": p2, "param3": p3, "param4": 0.0, "x": 0,
                                        "y": 0, "z": 0.0})
    checker.check_frame(wire)
    assert checker.violations == ["airspeed 28.0 outside the autopilot's 14..26"]


def test_before_the_autopilot_reported_the_field_limits_judge() -> None:
    checker, codec = _checker_told({"ROLL_LIMIT_DEG": 30.0})  # not all known yet
    wire = codec.encode("SET_ATTITUDE_TARGET",
                        {**attitude_target_fields(math.radians(33.0), 0),
                         "target_system": SYS, "target_component": mc.MAV_COMP_ID_AUTOPILOT1})
    checker.check_frame(wire)
    assert checker.report is None and checker.violations == []
