"""The autopilot's limits: what is asked for, the intersection, the stall cap, the
QuadPlane refusal."""

from __future__ import annotations

import math

import pytest

from companion.maths.models import VehicleLimits
from companion.mavlink.autopilot_limits import (
    FENCE_PARAMS,
    LIMIT_PARAMS,
    AutopilotLimits,
    load_factor_bank_cap,
)
from companion.testing.site import PAPER_LIMITS as FIELD


def known(**values: float) -> AutopilotLimits:
    lim = AutopilotLimits()
    base = {"AIRSPEED_MIN": 12.0, "AIRSPEED_MAX": 30.0, "ROLL_LIMIT_DEG": 35.0,
            "STALL_PREVENTION": 0.0, "Q_ENABLE": 0.0, "FENCE_ENABLE": 0.0, "FENCE_TYPE": 4.0,
            "FENCE_RADIUS": 300.0, "RLL2SRV_TCONST": 0.5, "RLL2SRV_RMAX": 0.0,
            "TECS_TIME_CONST": 5.0, "WP_LOITER_RAD": 80.0}
    for name, value in {**base, **values}.items():
        lim.on_value(name, value)
    return lim


def test_asks_for_what_is_missing_once_a_second() -> None:
    lim = AutopilotLimits()
    assert set(LIMIT_PARAMS) | set(FENCE_PARAMS) <= set(lim.due(0.0))
    assert lim.due(0.5) == []
    assert not lim.complete and lim.intersect(FIELD) == FIELD
    assert known().due(10.0) == []  # Q_ENABLE 0: no Q_GUIDED_MODE to ask for


def test_intersection() -> None:
    out = known(AIRSPEED_MAX=22.0, ROLL_LIMIT_DEG=30.0).intersect(FIELD)
    assert out.speed_max == 22.0 and out.speed_min == 12.0
    assert out.bank_max == pytest.approx(math.radians(30.0))
    assert out.accel_max == FIELD.accel_max


def test_stall_prevention_caps_the_bank_at_the_slowest_speed() -> None:
    assert load_factor_bank_cap(12.0, 12.0) == pytest.approx(math.radians(25.0))
    assert load_factor_bank_cap(24.0, 12.0) == pytest.approx(math.acos(0.25))
    out = known(STALL_PREVENTION=1.0).intersect(FIELD)
    assert out.bank_max == pytest.approx(math.radians(25.0))
    faster = VehicleLimits(18.0, 30.0, 3.0, math.radians(35.0))
    cap = math.acos((12.0 / 18.0) ** 2)
    assert known(STALL_PREVENTION=1.0).intersect(faster).bank_max == pytest.approx(
        min(cap, math.radians(35.0)))


def test_a_quadplane_guiding_as_vtol_is_refused() -> None:
    assert known().refusal == ""
    assert known(Q_ENABLE=1.0).refusal == ""
    assert "Q_GUIDED_MODE" in known(Q_ENABLE=1.0, Q_GUIDED_MODE=1.0).refusal


@pytest.mark.parametrize(("enable", "fence_type", "radius", "expected"), [
    (1.0, 2.0, 250.0, 250.0),   # the circle fence on
    (1.0, 7.0, 250.0, 250.0),   # circle among altitude and polygon
    (1.0, 4.0, 250.0, None),    # Plane's default FENCE_TYPE: polygon only
    (0.0, 2.0, 250.0, None),    # fence off
    (1.0, 2.0, 0.0, None),
])
def test_the_circle_fence_about_home(enable: float, fence_type: float, radius: float,
                                     expected: float | None) -> None:
    lim = known(FENCE_ENABLE=enable, FENCE_TYPE=fence_type, FENCE_RADIUS=radius)
    assert lim.fence_radius == expected
