"""The JSBSim aircraft (``uav.dynamics: jsbsim``) flies its demands like ArduPlane's inner
loops: the bank within a few degrees in about two time constants, the height held in a
turn, the airspeed demand followed at TECS's pace, and the wind carried."""

from __future__ import annotations

import math

import pytest

from companion.frames import LocalFrame
from companion.types import UAVState, VehicleLimits

pytest.importorskip("jsbsim")  # the declared optional extra; the test extra installs it

from sim_autopilot.vehicle.jsbsim_model import JSBSimDynamics

LIMITS = VehicleLimits(20.0, 35.0, 2.0, math.radians(35.0))
FRAME = LocalFrame(47.0, 8.0, 400.0)


def aircraft(speed: float = 25.0, course: float = 0.0,
             wind: tuple[float, float] = (0.0, 0.0)) -> JSBSimDynamics:
    return JSBSimDynamics(UAVState(0.0, 0.0, speed, course), LIMITS, frame=FRAME,
                          altitude_m=120.0, wind=wind)


def fly(d: JSBSimDynamics, seconds: float, dt: float = 0.02) -> list[tuple[float, float, float]]:
    """(bank deg, airspeed, height) after every step."""
    out = []
    for _ in range(round(seconds / dt)):
        d.step(dt)
        out.append((math.degrees(d.bank), d.airspeed, d.altitude))
    return out


def test_it_starts_trimmed_in_level_flight() -> None:
    d = aircraft()
    trace = fly(d, 5.0)
    assert all(abs(b) < 1.0 for b, _, _ in trace)
    assert all(abs(h - 120.0) < 1.0 for _, _, h in trace)
    assert abs(trace[-1][1] - 25.0) < 1.0
    assert d.state.north > 100.0 and abs(d.state.east) < 5.0  # course 0 = north


@pytest.mark.parametrize("bank_deg", [30.0, -30.0])
def test_the_bank_follows_the_demand_and_the_height_holds(bank_deg: float) -> None:
    d = aircraft()
    fly(d, 1.0)
    d.command_bank(math.radians(bank_deg))
    trace = fly(d, 8.0)
    reached = next(i for i, (b, _, _) in enumerate(trace) if abs(b - bank_deg) < 3.0)
    assert reached * 0.02 < 2.5  # about two roll time constants and the rate limit
    settled = [b for b, _, _ in trace[200:]]
    assert max(abs(b - bank_deg) for b in settled) < 3.0
    assert all(abs(h - 120.0) < 5.0 for _, _, h in trace)
    # The ground track turns the right way at about g tan(bank) / v.
    assert math.copysign(1.0, d.course) == math.copysign(1.0, bank_deg)


def test_the_bank_demand_is_clamped_to_the_roll_limit() -> None:
    d = aircraft()
    assert d.command_bank(math.radians(80.0)) == pytest.approx(LIMITS.bank_max)
    assert d.command_bank(float("nan")) == 0.0


def test_the_airspeed_follows_the_demand() -> None:
    d = aircraft()
    d.command_speed(30.0, 1.0)
    trace = fly(d, 25.0)
    assert abs(trace[-1][1] - 30.0) < 1.5
    assert all(abs(h - 120.0) < 5.0 for _, _, h in trace)
    d.command_speed(50.0, 1.0)  # beyond the limit: held at speed_max
    assert d.speed_target == LIMITS.speed_max


def test_the_wind_carries_the_aircraft() -> None:
    wind = (0.0, 5.0)  # blowing towards the east
    calm, windy = aircraft(), aircraft(wind=wind)
    fly(calm, 20.0)
    fly(windy, 20.0)
    assert calm.speed == pytest.approx(calm.airspeed, abs=0.3)
    # Ground velocity = air velocity (the airspeed along the heading, no sideslip) + wind.
    air_n, air_e = windy.ground_velocity[0] - wind[0], windy.ground_velocity[1] - wind[1]
    assert math.hypot(air_n, air_e) == pytest.approx(windy.airspeed, abs=0.5)
    assert math.remainder(math.atan2(air_e, air_n) - windy.heading, 2 * math.pi) == \
        pytest.approx(0.0, abs=math.radians(2.0))
    assert abs(math.remainder(windy.heading - windy.course, 2 * math.pi)) > math.radians(5.0)
