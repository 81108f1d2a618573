"""The ArduPlane-like GUIDED state machine (pure: no I/O)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.mavlink import constants as mav
from companion.mavlink.messages import quaternion_bank
from sim_autopilot.modes import GuidedModeMachine, ModeLimits, forces_roll

LIMITS = ModeLimits(roll_limit=math.radians(35), airspeed_min=12, airspeed_max=30,
                    airspeed_cruise=20, loiter_radius=60, accel_max=3)


def roll_target(bank: float, mask: int = 0xC6) -> dict[str, object]:
    return {"time_boot_ms": 0, "type_mask": mask,
            "q": [math.cos(bank / 2), math.sin(bank / 2), 0.0, 0.0]}


def machine() -> GuidedModeMachine:
    return GuidedModeMachine(LIMITS, initial_airspeed=20.0)


def test_starts_airborne_armed_in_guided_flying_level() -> None:
    m = machine()
    assert m.mode == mav.PLANE_MODE_GUIDED and m.armed and m.mode_name == "GUIDED"
    sp = m.update(0.0, 20.0)
    assert sp.bank == 0.0 and sp.airspeed == 20.0 and not sp.loitering


def test_0xc6_forces_roll_only_as_arduplane_reads_it() -> None:
    assert forces_roll(0xC6)
    assert forces_roll(0x07)  # attitude, no rates: all angles
    assert forces_roll(0x00)
    assert not forces_roll(0xFF)  # everything ignored
    assert not forces_roll(0xC7)  # roll rate and attitude both ignored


@given(st.floats(min_value=-1.5, max_value=1.5))
def test_quaternion_roll_inverts_bank_quaternion(bank: float) -> None:
    q = [math.cos(bank / 2), math.sin(bank / 2), 0.0, 0.0]
    assert quaternion_bank(q) == pytest.approx(bank, abs=1e-12)


def test_attitude_target_accepted_in_guided_and_held() -> None:
    m = machine()
    assert m.set_attitude_target(roll_target(0.3), now=10.0)
    assert m.update(10.0, 20.0).bank == pytest.approx(0.3)
    assert m.update(12.9, 20.0).bank == pytest.approx(0.3)
    assert m.next_event() == pytest.approx(13.0)


@pytest.mark.parametrize("mode", [mav.PLANE_MODE_LOITER, mav.PLANE_MODE_AUTO,
                                  mav.PLANE_MODE_RTL, mav.PLANE_MODE_FBWA])
def test_attitude_target_ignored_outside_guided(mode: int) -> None:
    m = machine()
    assert m.command(mav.MAV_CMD_DO_SET_MODE, [1, mode], now=0.0) == mav.MAV_RESULT_ACCEPTED
    assert not m.set_attitude_target(roll_target(0.3), now=1.0)
    assert m.rejected["attitude_not_guided"] == 1
    # ArduPlane answers a message with no COMMAND_ACK; the guided-only command is FAILED
    assert m.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 22, 1], 1.0) == mav.MAV_RESULT_FAILED


def test_mask_without_roll_and_bad_quaternion_are_ignored() -> None:
    m = machine()
    assert not m.set_attitude_target(roll_target(0.3, mask=0xFF), now=0.0)
    assert not m.set_attitude_target({"type_mask": 0xC6, "q": [0, 0, 0, 0]}, now=0.0)
    assert not m.set_attitude_target({"type_mask": 0xC6, "q": [math.nan, 0, 0, 0]}, now=0.0)
    assert m.rejected["attitude_mask_no_roll"] == 1
    assert m.rejected["attitude_bad_quaternion"] == 2


def test_bank_clamped_to_roll_limit_and_max_recorded() -> None:
    m = machine()
    m.set_attitude_target(roll_target(math.radians(60)), now=0.0)
    assert m.update(0.0, 20.0).bank == pytest.approx(math.radians(35))
    m.set_attitude_target(roll_target(math.radians(-80)), now=0.5)
    assert m.update(0.5, 20.0).bank == pytest.approx(math.radians(-35))
    assert m.max_abs_bank == pytest.approx(math.radians(35))


def test_forced_roll_dropped_after_3_s_then_loiter() -> None:
    m = machine()
    m.set_attitude_target(roll_target(-0.2), now=5.0)
    assert m.update(7.99, 20.0).bank == pytest.approx(-0.2)
    sp = m.update(8.0, 20.0)
    assert m.guided_timeouts == 1 and sp.loitering
    expected = math.atan(20.0**2 / (9.80665 * 60.0))  # steady turn of WP_LOITER_RAD
    assert sp.bank == pytest.approx(expected)
    assert m.update(20.0, 20.0).bank == pytest.approx(expected)  # constant bank
    assert m.guided_timeouts == 1 and m.next_event() == math.inf
    # a new setpoint takes over again
    m.set_attitude_target(roll_target(0.1), now=21.0)
    sp = m.update(21.0, 20.0)
    assert sp.bank == pytest.approx(0.1) and not sp.loitering


def test_regular_setpoints_never_time_out() -> None:
    m = machine()
    for k in range(50):
        m.set_attitude_target(roll_target(0.2), now=k * 0.2)
        m.update(k * 0.2 + 0.1, 20.0)
    assert m.guided_timeouts == 0


def test_airspeed_change_ramps_and_groundspeed_is_denied() -> None:
    m = machine()
    ok = m.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, [mav.SPEED_TYPE_AIRSPEED, 25.0, 1.5], 0.0)
    assert ok == mav.MAV_RESULT_ACCEPTED
    sp = m.update(0.0, 20.0)
    assert (sp.airspeed, sp.accel) == (25.0, 1.5)
    denied = m.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, [mav.SPEED_TYPE_GROUNDSPEED, 22, 1], 0.0)
    assert denied == mav.MAV_RESULT_DENIED
    assert m.update(0.0, 20.0).airspeed == 25.0  # unchanged
    assert m.rejected[f"cmd_{mav.MAV_CMD_GUIDED_CHANGE_SPEED}_result_{mav.MAV_RESULT_DENIED}"] == 1


def test_airspeed_outside_envelope_fails_and_zero_rate_is_instant() -> None:
    m = machine()
    assert m.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 31.0, 1], 0.0) == mav.MAV_RESULT_FAILED
    assert m.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 11.0, 1], 0.0) == mav.MAV_RESULT_FAILED
    assert m.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 30.0, 0], 0.0) == mav.MAV_RESULT_ACCEPTED
    assert m.update(0.0, 20.0).accel == 1000.0  # ArduPlane: param3 = 0 -> at once


def test_airspeed_ramp_through_dynamics() -> None:
    """The demand, applied by the vehicle dynamics, ramps at the commanded rate."""
    from companion.types import UAVState, VehicleLimits
    from sim_autopilot.dynamics import VehicleDynamics

    m = machine()
    veh = VehicleDynamics(UAVState(0, 0, 20, 0), VehicleLimits(12, 30, 3, math.radians(35)))
    m.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 24.0, 2.0], 0.0)
    for i in range(100):  # 1 s at 100 Hz
        sp = m.update(i * 0.01, veh.speed)
        veh.command_speed(sp.airspeed, sp.accel)
        veh.step(0.01)
    assert veh.speed == pytest.approx(22.0)


def test_mode_changes_and_acks() -> None:
    m = machine()
    assert m.command(mav.MAV_CMD_DO_SET_MODE, [0, mav.PLANE_MODE_LOITER], 0.0) == (
        mav.MAV_RESULT_UNSUPPORTED)  # no custom-mode flag
    assert m.command(mav.MAV_CMD_DO_SET_MODE, [1, 99], 0.0) == mav.MAV_RESULT_FAILED
    assert m.set_mode(1, mav.PLANE_MODE_LOITER, 0.0) == mav.MAV_RESULT_ACCEPTED
    assert m.mode == mav.PLANE_MODE_LOITER and m.update(0.0, 20.0).loitering
    assert m.set_mode(1, mav.PLANE_MODE_MANUAL, 0.0) == mav.MAV_RESULT_ACCEPTED
    assert m.update(0.0, 20.0).bank == 0.0
    assert m.set_mode(1, mav.PLANE_MODE_GUIDED, 0.0) == mav.MAV_RESULT_ACCEPTED
    assert m.set_attitude_target(roll_target(0.1), now=1.0)
    assert m.mode_changes == 3


def test_unknown_command_unsupported_and_disarm_needs_force() -> None:
    m = machine()
    assert m.command(12345, [], 0.0) == mav.MAV_RESULT_UNSUPPORTED
    assert m.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [0, 0], 0.0) == mav.MAV_RESULT_FAILED
    assert m.armed
    assert m.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [0, 21196], 0.0) == mav.MAV_RESULT_ACCEPTED
    assert not m.armed
