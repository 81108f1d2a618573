"""The ArduPlane-like GUIDED state machine (pure: no I/O)."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.frames import LocalFrame
from companion.maths.exact_step import G
from companion.mavlink import constants as mc
from companion.mavlink.messages import do_reposition_fields, quaternion_bank
from companion.testing.site import PAPER_LIMITS
from companion.types import UAVState, VehicleLimits
from sim_autopilot.autopilot.commands import MAV_CMD_GUIDED_CHANGE_ALTITUDE
from sim_autopilot.autopilot.modes import GuidedModeMachine, Setpoint, forces_roll
from sim_autopilot.autopilot.navigation import NavState, load_factor_roll_limit
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.vehicle.kinematic import KinematicDynamics

FRAME = LocalFrame(47.397742, 8.545594, 488.0)
#: The bundled scenarios' vehicle: the paper's envelope, no stall prevention.
PAPER = {"AIRSPEED_MIN": 12, "AIRSPEED_MAX": 30, "AIRSPEED_CRUISE": 20, "ROLL_LIMIT_DEG": 35,
         "STALL_PREVENTION": 0}
ALT = 120.0


def roll_target(bank: float, mask: int = 0xC6) -> dict[str, object]:
    return {"time_boot_ms": 0, "type_mask": mask,
            "q": [math.cos(bank / 2), math.sin(bank / 2), 0.0, 0.0]}


def machine(**overrides: float) -> GuidedModeMachine:
    return GuidedModeMachine(autopilot_params({**PAPER, **overrides}), frame=FRAME,
                             initial_airspeed=20.0)


def at(north: float = 0.0, east: float = 0.0, course: float = 0.0, speed: float = 20.0,
       altitude: float = ALT) -> NavState:
    return NavState(north, east, course, speed, altitude)


class Flight:
    """A machine flying a KinematicDynamics at 50 Hz (no lag), as GuidedAirframe does."""

    def __init__(self, m: GuidedModeMachine, north: float = 0.0, east: float = 0.0,
                 course: float = math.pi / 2, bank_max_deg: float = 35.0) -> None:
        self.m = m
        self.veh = KinematicDynamics(UAVState(north, east, 20.0, course),
                                   VehicleLimits(12, 30, 3, math.radians(bank_max_deg)))
        self.t = 0.0
        self.sp: Setpoint = m.update(0.0, self.state())

    def state(self) -> NavState:
        v = self.veh
        return NavState(v.north, v.east, v.course, v.speed, ALT)

    def fly(self, seconds: float, every: float | None = None, bank: float = 0.0) -> None:
        """Fly ``seconds``; with ``every``, re-send a forced roll of ``bank`` that often."""
        next_cmd = self.t
        for _ in range(round(seconds / 0.02)):
            if every is not None and self.t >= next_cmd - 1e-9:
                self.m.set_attitude_target(roll_target(bank), self.t)
                next_cmd += every
            self.sp = self.m.update(self.t, self.state())
            self.veh.command_bank(self.sp.bank)
            self.veh.command_speed(self.sp.airspeed, self.sp.accel)
            self.veh.step(0.02)
            self.t = round(self.t + 0.02, 9)

    def distance_to(self, north: float, east: float) -> float:
        return math.hypot(self.veh.north - north, self.veh.east - east)

    def radius_range(self, north: float, east: float, seconds: float) -> tuple[float, float]:
        dists = []
        for _ in range(round(seconds)):
            self.fly(1.0)
            dists.append(self.distance_to(north, east))
        return min(dists), max(dists)


# -- forced roll --------------------------------------------------------------------


def test_starts_in_guided_with_the_entry_waypoint_and_circles_it() -> None:
    m = machine()
    assert m.mode == mc.PLANE_MODE_GUIDED and m.armed and m.mode_name == "GUIDED"
    sp = m.update(0.0, at(100.0, -50.0))
    assert m.waypoint is not None and (m.waypoint.north, m.waypoint.east) == (100.0, -50.0)
    assert m.waypoint.altitude == ALT and m.demanded_altitude == ALT
    # No forced roll yet: ArduPlane's own navigation (calc_nav_roll) circles the point.
    assert sp.loitering and sp.airspeed == 20.0 and sp.bank > 0.0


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
    assert m.update(10.0, at()).bank == pytest.approx(0.3)
    assert m.update(12.9, at()).bank == pytest.approx(0.3)
    assert m.next_event() == pytest.approx(13.0)


@pytest.mark.parametrize("mode", [mc.PLANE_MODE_LOITER, mc.PLANE_MODE_AUTO,
                                  mc.PLANE_MODE_RTL, mc.PLANE_MODE_FBWA])
def test_attitude_target_ignored_outside_guided(mode: int) -> None:
    m = machine()
    m.update(0.0, at())
    assert m.command(mc.MAV_CMD_DO_SET_MODE, [1, mode], now=0.0) == mc.MAV_RESULT_ACCEPTED
    assert not m.set_attitude_target(roll_target(0.3), now=1.0)
    assert m.rejected["attitude_not_guided"] == 1
    # ArduPlane answers a message with no COMMAND_ACK; the guided-only command is FAILED
    assert m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 22, 1], 1.0) == mc.MAV_RESULT_FAILED


def test_auto_without_a_mission_completes_into_rtl() -> None:
    m = machine()
    m.update(0.0, at(500.0, 0.0))
    assert m.command(mc.MAV_CMD_DO_SET_MODE, [1, mc.PLANE_MODE_AUTO], 0.0) == 0
    assert m.mode == mc.PLANE_MODE_RTL
    assert (mc.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL") in m.messages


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
    assert m.update(0.0, at()).bank == pytest.approx(math.radians(35))
    m.set_attitude_target(roll_target(math.radians(-80)), now=0.5)
    assert m.update(0.5, at()).bank == pytest.approx(math.radians(-35))
    assert m.max_abs_bank == pytest.approx(math.radians(35))


def test_regular_setpoints_never_time_out() -> None:
    m = machine()
    for k in range(50):
        m.set_attitude_target(roll_target(0.2), now=k * 0.2)
        m.update(k * 0.2 + 0.1, at())
    assert m.guided_timeouts == 0


# -- the fallback: ArduPlane flies back to the guided waypoint ------------------------


def test_fallback_flies_back_to_the_entry_waypoint_not_a_loiter_in_place() -> None:
    """After 2 km of forced roll (wings level, flying east), the companion goes quiet:
    ArduPlane flies back to where GUIDED was entered and circles it at WP_LOITER_RAD."""
    f = Flight(machine(), north=0.0, east=0.0, course=math.pi / 2)
    f.fly(100.0, every=0.5, bank=0.0)
    assert f.distance_to(0.0, 0.0) > 1900.0
    quiet_at = f.t  # the last setpoint went at 99.5 s
    f.fly(2.4)
    assert f.m.guided_timeouts == 0 and f.sp.bank == 0.0  # still the forced roll
    f.fly(0.2)
    assert f.m.guided_timeouts == 1 and f.sp.loitering
    assert f.t <= f.m.next_event() <= f.t + 0.1 + 1e-9  # navigate() at 10 Hz from now on
    f.fly(200.0)  # 4 km at 20 m/s is enough to be back and settled
    lo, hi = f.radius_range(0.0, 0.0, 60.0)
    assert lo > 50.0 and hi < 70.0, (lo, hi)  # circling the entry point at 60 m
    assert f.m.waypoint is not None and f.m.waypoint.altitude == ALT
    assert quiet_at > 0 and f.m.guided_timeouts == 1


def test_wp_loiter_rad_sets_radius_and_its_sign_the_direction() -> None:
    f = Flight(machine(WP_LOITER_RAD=-120), north=0.0, east=0.0)
    f.fly(150.0)
    lo, hi = f.radius_range(0.0, 0.0, 60.0)
    assert lo > 110.0 and hi < 130.0
    assert f.sp.bank < 0.0  # negative radius: counter-clockwise, left bank


def test_load_factor_roll_limit_is_update_load_factor() -> None:
    lim = math.radians(80)
    assert load_factor_roll_limit(12.0, 12.0, lim) == pytest.approx(math.radians(25))
    assert load_factor_roll_limit(10.0, 12.0, lim) == pytest.approx(math.radians(25))
    assert math.degrees(load_factor_roll_limit(14.4, 12.0, lim)) == pytest.approx(46.0, abs=0.1)
    assert load_factor_roll_limit(13.0, 12.0, lim) >= math.radians(25)
    assert load_factor_roll_limit(60.0, 12.0, math.radians(35)) == pytest.approx(math.radians(35))


def test_stall_prevention_caps_the_forced_roll_at_low_airspeed() -> None:
    m = machine(STALL_PREVENTION=1, ROLL_LIMIT_DEG=60)
    m.set_attitude_target(roll_target(math.radians(55)), now=0.0)
    assert math.degrees(m.update(0.0, at(speed=12.0)).bank) == pytest.approx(25.0)
    assert math.degrees(m.update(0.0, at(speed=14.4)).bank) == pytest.approx(46.0, abs=0.1)
    assert math.degrees(m.update(0.0, at(speed=30.0)).bank) == pytest.approx(55.0)
    off = machine(STALL_PREVENTION=0, ROLL_LIMIT_DEG=60)
    off.set_attitude_target(roll_target(math.radians(55)), now=0.0)
    assert math.degrees(off.update(0.0, at(speed=12.0)).bank) == pytest.approx(55.0)


def test_arduplane_defaults_stall_prevention_on_and_45_deg() -> None:
    m = GuidedModeMachine(frame=FRAME)
    assert m.limits.stall_prevention and m.limits.roll_limit == pytest.approx(math.radians(45))
    m.set_attitude_target(roll_target(math.radians(44)), now=0.0)
    # AIRSPEED_MIN 9: at 9 m/s the cap is 25 deg
    assert math.degrees(m.update(0.0, at(speed=9.0)).bank) == pytest.approx(25.0)


# -- speeds -------------------------------------------------------------------------


def test_airspeed_change_ramps_and_groundspeed_is_denied() -> None:
    m = machine()
    ok = m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [mc.SPEED_TYPE_AIRSPEED, 25.0, 1.5], 0.0)
    assert ok == mc.MAV_RESULT_ACCEPTED
    sp = m.update(0.0, at())
    assert (sp.airspeed, sp.accel) == (25.0, 1.5)
    denied = m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [mc.SPEED_TYPE_GROUNDSPEED, 22, 1], 0.0)
    assert denied == mc.MAV_RESULT_DENIED
    assert m.update(0.0, at()).airspeed == 25.0  # unchanged
    assert m.rejected[f"cmd_{mc.MAV_CMD_GUIDED_CHANGE_SPEED}_result_{mc.MAV_RESULT_DENIED}"] == 1


def test_airspeed_outside_envelope_fails_and_zero_rate_is_instant() -> None:
    m = machine()
    assert m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 31.0, 1], 0.0) == mc.MAV_RESULT_FAILED
    assert m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 11.0, 1], 0.0) == mc.MAV_RESULT_FAILED
    assert m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 30.0, 0], 0.0) == mc.MAV_RESULT_ACCEPTED
    assert m.update(0.0, at()).accel == 1000.0  # ArduPlane: param3 = 0 -> at once


def test_arduplane_default_airspeed_max_22_refuses_the_paper_speeds() -> None:
    m = GuidedModeMachine(frame=FRAME)
    assert m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 25.0, 1], 0.0) == mc.MAV_RESULT_FAILED
    assert m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 22.0, 1], 0.0) == mc.MAV_RESULT_ACCEPTED


def test_firmware_without_guided_slew_answers_unsupported() -> None:
    m = machine(SIM_GUIDED_SLEW=0)
    for cmd in (mc.MAV_CMD_GUIDED_CHANGE_SPEED, MAV_CMD_GUIDED_CHANGE_ALTITUDE):
        assert m.command(cmd, [0, 20.0, 1, 0, 0, 0, 100.0], 0.0) == mc.MAV_RESULT_UNSUPPORTED
    # ... and the fallback a companion would use, DO_CHANGE_SPEED, still works
    assert m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [0, 25.0, -1], 0.0) == mc.MAV_RESULT_ACCEPTED
    assert m.update(0.0, at()).airspeed == 25.0


def test_airspeed_ramp_through_dynamics() -> None:
    """The demand, applied by the vehicle dynamics, ramps at the commanded rate."""
    m = machine()
    veh = KinematicDynamics(UAVState(0, 0, 20, 0), PAPER_LIMITS)
    m.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0, 24.0, 2.0], 0.0)
    for i in range(100):  # 1 s at 100 Hz
        sp = m.update(i * 0.01, at(veh.north, veh.east, veh.course, veh.speed))
        veh.command_speed(sp.airspeed, sp.accel)
        veh.step(0.01)
    assert veh.speed == pytest.approx(22.0)


def test_do_change_speed_as_arduplane() -> None:
    m = machine()
    m.update(0.0, at())
    r = m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [0, 26.0, -1], 0.0)
    assert r == mc.MAV_RESULT_ACCEPTED and m.update(0.0, at()).airspeed == 26.0
    assert (mc.MAV_SEVERITY_INFO, "Set airspeed 26 m/s") in m.messages
    assert m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [0, 31.0, -1], 0.0) == mc.MAV_RESULT_FAILED
    assert m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [0, -1.0, -1], 0.0) == mc.MAV_RESULT_FAILED
    assert m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [0, -2.0, -1], 0.0) == mc.MAV_RESULT_ACCEPTED
    assert m.update(0.0, at()).airspeed == 20.0  # -2: back to AIRSPEED_CRUISE
    # a ground speed is accepted, as the minimum ground speed (no wind: the airspeed)
    assert m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [1, 24.0, -1], 0.0) == mc.MAV_RESULT_ACCEPTED
    assert m.params.value("MIN_GROUNDSPEED") == 24.0 and m.update(0.0, at()).airspeed == 24.0
    assert m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [0, 99.0, 50], 0.0) == mc.MAV_RESULT_ACCEPTED
    # outside GUIDED / AUTO / AVOID_ADSB it is FAILED
    m.command(mc.MAV_CMD_DO_SET_MODE, [1, mc.PLANE_MODE_LOITER], 0.0)
    assert m.command(mc.MAV_CMD_DO_CHANGE_SPEED, [0, 22.0, -1], 0.0) == mc.MAV_RESULT_FAILED


# -- modes --------------------------------------------------------------------------


def test_mode_changes_and_acks() -> None:
    m = machine()
    m.update(0.0, at())
    assert m.command(mc.MAV_CMD_DO_SET_MODE, [0, mc.PLANE_MODE_LOITER], 0.0) == (
        mc.MAV_RESULT_DENIED)  # no custom-mode flag: _set_mode_common() DENIES
    assert m.command(mc.MAV_CMD_DO_SET_MODE, [1, 99], 0.0) == mc.MAV_RESULT_FAILED
    assert m.set_mode(1, mc.PLANE_MODE_LOITER, 0.0) == mc.MAV_RESULT_ACCEPTED
    assert m.mode == mc.PLANE_MODE_LOITER and m.update(0.0, at()).loitering
    assert m.set_mode(1, mc.PLANE_MODE_MANUAL, 0.0) == mc.MAV_RESULT_ACCEPTED
    assert m.update(0.0, at()).bank == 0.0
    assert m.set_mode(1, mc.PLANE_MODE_GUIDED, 0.0) == mc.MAV_RESULT_ACCEPTED
    assert m.set_attitude_target(roll_target(0.1), now=1.0)
    assert m.mode_changes == 3


def test_reentering_guided_sets_a_new_waypoint_where_it_is_entered() -> None:
    m = machine()
    m.update(0.0, at(0.0, 0.0))
    m.set_mode(1, mc.PLANE_MODE_FBWA, 1.0)
    m.update(50.0, at(800.0, 300.0))
    m.set_mode(1, mc.PLANE_MODE_GUIDED, 50.0)
    assert m.waypoint is not None and (m.waypoint.north, m.waypoint.east) == (800.0, 300.0)
    m.set_mode(1, mc.PLANE_MODE_GUIDED, 51.0)  # the current mode: a no-op
    assert m.mode_changes == 2


def test_rtl_flies_home_and_circles_it() -> None:
    f = Flight(machine(), north=1500.0, east=0.0)
    f.m.set_mode(1, mc.PLANE_MODE_RTL, 0.0)
    assert f.m.waypoint is not None and f.m.waypoint.altitude == 100.0  # RTL_ALTITUDE
    f.fly(150.0)
    lo, hi = f.radius_range(0.0, 0.0, 60.0)
    assert lo > 50.0 and hi < 70.0


def test_unknown_command_unsupported_and_disarm_needs_force() -> None:
    m = machine()
    assert m.command(12345, [], 0.0) == mc.MAV_RESULT_UNSUPPORTED
    assert m.command(mc.MAV_CMD_COMPONENT_ARM_DISARM, [0, 0], 0.0) == mc.MAV_RESULT_FAILED
    assert m.armed
    assert m.command(mc.MAV_CMD_COMPONENT_ARM_DISARM, [0, 21196], 0.0) == mc.MAV_RESULT_ACCEPTED
    assert not m.armed


# -- DO_REPOSITION and altitude -----------------------------------------------------


def reposition(m: GuidedModeMachine, north: float, east: float, alt_amsl: float,
               now: float = 0.0, **kw: Any) -> int:
    f = do_reposition_fields(FRAME, north, east, alt_amsl, **kw)
    params = [f["param1"], f["param2"], f["param3"], f["param4"], f["x"], f["y"], f["z"]]
    return m.command(mc.MAV_CMD_DO_REPOSITION, params, now, f["frame"])


def test_do_reposition_moves_the_guided_waypoint_and_the_fallback_follows() -> None:
    f = Flight(machine(), north=0.0, east=0.0)
    assert reposition(f.m, 600.0, -400.0, FRAME.alt_m + 150.0, radius=90.0, ccw=True) == 0
    wp = f.m.waypoint
    assert wp is not None and wp.north == pytest.approx(600.0, abs=0.05)
    assert wp.east == pytest.approx(-400.0, abs=0.05) and wp.altitude == pytest.approx(150.0)
    point = f.m.loiter_point()
    assert point is not None and point.radius == 90.0 and point.direction == -1
    f.fly(150.0)
    lo, hi = f.radius_range(600.0, -400.0, 60.0)
    assert lo > 80.0 and hi < 100.0 and f.sp.bank < 0


def test_do_reposition_result_codes() -> None:
    m = machine()
    m.update(0.0, at())
    alt = FRAME.alt_m + 120.0
    assert m.command(mc.MAV_CMD_DO_REPOSITION, [-1, 0, 0, 0, 0, 0, alt], 0.0,
                     mc.MAV_FRAME_GLOBAL_INT) == mc.MAV_RESULT_DENIED  # lat = lon = 0
    f = do_reposition_fields(FRAME, 100.0, 0.0, 120.0)
    bad_frame = [f["param1"], 0, 0, 0, f["x"], f["y"], 120.0]
    assert m.command(mc.MAV_CMD_DO_REPOSITION, bad_frame, 0.0, mc.MAV_FRAME_LOCAL_NED) == (
        mc.MAV_RESULT_DENIED)
    m.set_mode(1, mc.PLANE_MODE_LOITER, 0.0)
    assert reposition(m, 100.0, 0.0, alt) == mc.MAV_RESULT_FAILED  # not GUIDED, no flag
    assert reposition(m, 100.0, 0.0, alt, change_mode=True) == mc.MAV_RESULT_ACCEPTED
    assert m.mode == mc.PLANE_MODE_GUIDED


def test_guided_change_altitude_is_tracked_and_reported() -> None:
    m = machine()
    m.update(0.0, at())
    cmd = MAV_CMD_GUIDED_CHANGE_ALTITUDE
    assert m.command(cmd, [0, 0, 2.0, 0, 0, 0, 0.0], 0.0, mc.MAV_FRAME_GLOBAL_RELATIVE_ALT) == (
        mc.MAV_RESULT_DENIED)  # 0 (and -1) refused
    assert m.command(cmd, [0, 0, 2.0, 0, 0, 0, 150.0], 0.0, mc.MAV_FRAME_LOCAL_NED) == (
        mc.MAV_RESULT_DENIED)
    assert m.command(cmd, [0, 0, 2.0, 0, 0, 0, 150.0], 0.0,
                     mc.MAV_FRAME_GLOBAL_RELATIVE_ALT) == mc.MAV_RESULT_ACCEPTED
    assert m.demanded_altitude == 150.0 and m.guided_altitude == (150.0, 2.0)
    assert m.command(cmd, [0, 0, 0, 0, 0, 0, FRAME.alt_m + 90.0], 0.0,
                     mc.MAV_FRAME_GLOBAL) == mc.MAV_RESULT_ACCEPTED
    assert m.demanded_altitude == pytest.approx(90.0)
    m.set_mode(1, mc.PLANE_MODE_FBWA, 1.0)
    assert m.command(cmd, [0, 0, 0, 0, 0, 0, 150.0], 1.0,
                     mc.MAV_FRAME_GLOBAL_RELATIVE_ALT) == mc.MAV_RESULT_FAILED


# -- QuadPlane ----------------------------------------------------------------------


def test_q_guided_mode_stops_forced_roll_at_the_waypoint() -> None:
    m = machine(Q_ENABLE=1, Q_GUIDED_MODE=1)
    m.update(0.0, at())  # GUIDED entered here: the waypoint is reached at once
    m.update(0.1, at())
    assert m.vtol_loiter
    assert m.set_attitude_target(roll_target(-0.3), now=0.2)
    assert m.rejected["attitude_vtol_loiter"] == 1
    assert m.update(0.2, at()).bank != pytest.approx(-0.3)
    plain = machine(Q_ENABLE=1)  # Q_GUIDED_MODE 0: roll commands work
    plain.update(0.0, at())
    plain.set_attitude_target(roll_target(-0.3), now=0.1)
    assert plain.update(0.1, at()).bank == pytest.approx(-0.3)


def test_loiter_bank_is_the_steady_turn_on_the_circle() -> None:
    from sim_autopilot.autopilot.navigation import LoiterPoint, loiter_bank

    point = LoiterPoint(0.0, 0.0, ALT, 60.0, 1)
    # South of the centre, flying west: on the clockwise circle, exactly on course.
    bank = loiter_bank(at(-60.0, 0.0, course=-math.pi / 2), point)
    assert bank == pytest.approx(math.atan(20.0**2 / (G * 60.0)), abs=1e-6)
    ccw = LoiterPoint(0.0, 0.0, ALT, 60.0, -1)
    assert loiter_bank(at(-60.0, 0.0, course=math.pi / 2), ccw) == pytest.approx(-bank, abs=1e-6)
