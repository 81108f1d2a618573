"""Ground speed to airspeed in the wind, and the MAVLink WIND direction convention."""

from __future__ import annotations

import math

import pytest

from companion.maths.airspeed import airspeed_for_groundspeed, airspeed_setpoint
from companion.mavlink.messages import wind_vector
from companion.testing.site import PAPER_LIMITS
from companion.types import UAVState


def test_wind_from_the_north_blows_south() -> None:
    n, e = wind_vector(0.0, 5.0)
    assert (n, e) == (pytest.approx(-5.0), pytest.approx(0.0, abs=1e-12))


def test_wind_from_the_east_blows_west() -> None:
    n, e = wind_vector(90.0, 4.0)
    assert (n, e) == (pytest.approx(0.0, abs=1e-12), pytest.approx(-4.0))


def test_wind_from_the_south_west_blows_north_east() -> None:
    n, e = wind_vector(225.0, math.sqrt(2.0))
    assert (n, e) == (pytest.approx(1.0), pytest.approx(1.0))


def test_a_headwind_needs_more_airspeed_a_tailwind_less() -> None:
    east = math.pi / 2
    assert airspeed_for_groundspeed(20.0, east, *wind_vector(90.0, 5.0)) == pytest.approx(25.0)
    assert airspeed_for_groundspeed(20.0, east, *wind_vector(270.0, 5.0)) == pytest.approx(15.0)
    north = 0.0
    assert airspeed_for_groundspeed(20.0, north, *wind_vector(0.0, 5.0)) == pytest.approx(25.0)
    assert airspeed_for_groundspeed(20.0, north, *wind_vector(180.0, 5.0)) == pytest.approx(15.0)


def test_a_crosswind_adds_in_quadrature() -> None:
    assert airspeed_for_groundspeed(20.0, 0.0, 0.0, 15.0) == pytest.approx(25.0)
    assert airspeed_for_groundspeed(20.0, 0.0) == pytest.approx(20.0)


def test_the_setpoint_follows_the_acceleration_and_stays_in_the_limits() -> None:
    lim = PAPER_LIMITS
    uav = UAVState(0.0, 0.0, 20.0, 0.0)
    assert airspeed_setpoint(uav, 1.0, lim, 2.0) == pytest.approx(min(22.0, lim.speed_max))
    assert airspeed_setpoint(uav, -1.0, lim, 2.0) == pytest.approx(max(18.0, lim.speed_min))
    assert airspeed_setpoint(uav, 100.0, lim, 1.0) == lim.speed_max
    assert airspeed_setpoint(uav, -100.0, lim, 1.0) == lim.speed_min
    # in a wind the planner's speed is the airspeed, clamped to the limits either way
    assert airspeed_setpoint(uav, 100.0, lim, 1.0, (-3.0, 0.0)) == lim.speed_max
    assert airspeed_setpoint(uav, -100.0, lim, 1.0, (3.0, 0.0)) == lim.speed_min
    # the airspeed (23 m/s into a 3 m/s headwind) plus a T; a wild report is ignored
    assert airspeed_setpoint(uav, 1.0, lim, 2.0, (-3.0, 0.0)) == pytest.approx(
        min(25.0, lim.speed_max))
    assert airspeed_setpoint(uav, 1.0, lim, 2.0, (math.nan, 0.0)) == pytest.approx(
        min(22.0, lim.speed_max))
