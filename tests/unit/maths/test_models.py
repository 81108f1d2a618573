"""Kinematic model (1), CV target model (2)-(3) and radar model (4)-(6).

Every expected value is computed by hand (or by an independent formula) in the
test, never by re-calling the function under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.maths.angles import bearing, wrap_pi, wrap_pi_array
from companion.maths.models import (
    G,
    clamp_control,
    cv_process_noise,
    cv_transition,
    measurement_std,
    polar_jacobian,
    polar_measurement,
    uav_step,
)
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Control, UAVState, VehicleLimits


# --------------------------------------------------------------------------- (1)
def test_gravity_constant():
    assert G == 9.80665


def test_straight_flight_north():
    s = UAVState(north=10.0, east=-5.0, speed=20.0, course=0.0)
    out = uav_step(s, Control(0.0, 0.0), 1.0, LIM)
    assert out.north == pytest.approx(30.0)
    assert out.east == pytest.approx(-5.0, abs=1e-12)
    assert out.speed == pytest.approx(20.0)
    assert out.course == pytest.approx(0.0, abs=1e-15)


def test_straight_flight_east_and_diagonal():
    # course 90 deg clockwise from north = due east: only y (east) changes.
    s = UAVState(0.0, 0.0, 25.0, math.pi / 2)
    out = uav_step(s, Control(0.0, 0.0), 2.0, LIM)
    assert out.north == pytest.approx(0.0, abs=1e-9)
    assert out.east == pytest.approx(50.0)
    # course 135 deg: south-east, components 20*cos(135), 20*sin(135) = (-14.142, 14.142)
    s = UAVState(100.0, 100.0, 20.0, math.radians(135.0))
    out = uav_step(s, Control(0.0, 0.0), 1.0, LIM)
    assert out.north == pytest.approx(100.0 - 20.0 / math.sqrt(2.0))
    assert out.east == pytest.approx(100.0 + 20.0 / math.sqrt(2.0))


def test_right_turn_positive_bank_increases_course():
    s = UAVState(0.0, 0.0, 20.0, 0.0)
    phi = math.radians(30.0)
    out = uav_step(s, Control(0.0, phi), 1.0, LIM)
    # hand value: 9.80665 * tan(30 deg) / 20 = 9.80665 * 0.5773502692 / 20 = 0.2830936...
    assert out.course == pytest.approx(0.2830936, rel=1e-6)
    assert out.course > 0.0  # clockwise from north = to the right (east)
    # position uses the course *before* the turn (eq. 1)
    assert out.north == pytest.approx(20.0)
    assert out.east == pytest.approx(0.0, abs=1e-12)
    # the next step now moves east as well
    out2 = uav_step(out, Control(0.0, 0.0), 1.0, LIM)
    assert out2.east == pytest.approx(20.0 * math.sin(0.2830936), rel=1e-6)
    left = uav_step(s, Control(0.0, -phi), 1.0, LIM)
    assert left.course == pytest.approx(-0.2830936, rel=1e-6)


def test_turn_rate_uses_speed_before_acceleration():
    s = UAVState(0.0, 0.0, 15.0, 0.0)
    out = uav_step(s, Control(3.0, math.radians(20.0)), 1.0, LIM)
    assert out.speed == pytest.approx(18.0)
    assert out.course == pytest.approx(9.80665 * math.tan(math.radians(20.0)) / 15.0)


def test_course_wraps_to_pi_interval():
    s = UAVState(0.0, 0.0, 12.0, math.radians(179.0))
    out = uav_step(s, Control(0.0, math.radians(35.0)), 1.0, LIM)
    raw = math.radians(179.0) + 9.80665 * math.tan(math.radians(35.0)) / 12.0
    assert -math.pi < out.course <= math.pi
    assert out.course == pytest.approx(raw - 2.0 * math.pi)


@pytest.mark.parametrize(
    ("v0", "a", "dt", "expected"),
    [
        (29.0, 3.0, 1.0, 30.0),  # clamp at V_max
        (13.0, -3.0, 1.0, 12.0),  # clamp at V_min
        (20.0, 3.0, 1.0, 23.0),  # interior
        (20.0, -2.0, 0.5, 19.0),
        (30.0, 1.0, 1.0, 30.0),
        (12.0, -1.0, 1.0, 12.0),
    ],
)
def test_speed_clamping(v0, a, dt, expected):
    out = uav_step(UAVState(0.0, 0.0, v0, 0.3), Control(a, 0.0), dt, LIM)
    assert out.speed == pytest.approx(expected)
    # position always uses the pre-step speed
    assert math.hypot(out.north, out.east) == pytest.approx(v0 * dt)


def test_clamp_control_projects_and_kills_nan():
    u = clamp_control(Control(10.0, -2.0), LIM)
    assert u.accel == 3.0 and u.bank == pytest.approx(-math.radians(35.0))
    u = clamp_control(Control(float("nan"), float("inf")), LIM)
    assert u.accel == 0.0 and u.bank == 0.0
    u = clamp_control(Control(-1.5, 0.2), LIM)
    assert (u.accel, u.bank) == (-1.5, 0.2)


def test_vehicle_limits_validation():
    with pytest.raises(ValueError):
        VehicleLimits(0.0, 10.0, 1.0, 0.5)
    with pytest.raises(ValueError):
        VehicleLimits(20.0, 10.0, 1.0, 0.5)
    with pytest.raises(ValueError):
        VehicleLimits(10.0, 20.0, 1.0, math.pi / 2)


# ------------------------------------------------------------------------ (2)-(3)
@pytest.mark.parametrize("dt", [0.1, 1.0, 2.5])
def test_cv_transition_closed_form(dt):
    expected = np.array(
        [[1.0, 0.0, dt, 0.0], [0.0, 1.0, 0.0, dt], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    )
    np.testing.assert_array_equal(cv_transition(dt), expected)
    x = np.array([10.0, -4.0, 3.0, 2.0])
    np.testing.assert_allclose(cv_transition(dt) @ x, [10 + 3 * dt, -4 + 2 * dt, 3, 2])


def _q_by_integration(dt: float, q: float, n: int = 4000) -> np.ndarray:
    """Q = int_0^dt Phi(s) L q^2 L^T Phi(s)^T ds, numerically (midpoint rule)."""
    out = np.zeros((4, 4))
    h = dt / n
    lmat = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    for k in range(n):
        s = (k + 0.5) * h
        phi = np.eye(4)
        phi[0, 2] = phi[1, 3] = s
        m = phi @ lmat
        out += q * q * (m @ m.T) * h
    return out


@pytest.mark.parametrize(("dt", "q"), [(1.0, 0.5), (0.2, 2.0), (3.0, 0.05)])
def test_cv_process_noise_closed_form(dt, q):
    qm = cv_process_noise(dt, q)
    np.testing.assert_allclose(qm, _q_by_integration(dt, q), rtol=1e-6, atol=1e-15)
    # hand values for dt = 1, q = 0.5: q^2 = 0.25 -> 1/12, 1/8, 1/4
    if dt == 1.0:
        assert qm[0, 0] == pytest.approx(0.25 / 3) and qm[0, 2] == pytest.approx(0.125)
        assert qm[2, 2] == pytest.approx(0.25) and qm[1, 3] == pytest.approx(0.125)
        assert qm[0, 1] == 0.0 and qm[0, 3] == 0.0 and qm[2, 3] == 0.0


@pytest.mark.parametrize(("dt", "q"), [(1e-3, 0.1), (1.0, 0.5), (10.0, 3.0)])
def test_cv_process_noise_spd(dt, q):
    qm = cv_process_noise(dt, q)
    np.testing.assert_array_equal(qm, qm.T)
    assert np.all(np.linalg.eigvalsh(qm) > 0.0)
    np.linalg.cholesky(qm)


# ------------------------------------------------------------------------ (4)-(6)
@pytest.mark.parametrize(
    ("rel", "r", "b"),
    [
        ((100.0, 0.0), 100.0, 0.0),  # due north
        ((0.0, 100.0), 100.0, math.pi / 2),  # due east: bearing +90 (clockwise)
        ((0.0, -50.0), 50.0, -math.pi / 2),  # due west
        ((-30.0, 0.0), 30.0, math.pi),  # due south: +pi, not -pi
        ((3.0, 4.0), 5.0, math.atan(4.0 / 3.0)),
        ((-3.0, -4.0), 5.0, -math.pi + math.atan(4.0 / 3.0)),
    ],
)
def test_polar_measurement_hand_values(rel, r, b):
    out = polar_measurement(np.array(rel))
    assert out[0] == pytest.approx(r)
    assert out[1] == pytest.approx(b)
    assert bearing(rel[0], rel[1]) == pytest.approx(b)


def test_measurement_std_proportional_to_range():
    assert measurement_std(500.0, 0.01, 1e-4) == pytest.approx((5.0, 0.05))
    assert measurement_std(0.0, 0.01, 1e-4) == (0.0, 0.0)


@pytest.mark.parametrize("rel", [(300.0, -120.0), (-50.0, 10.0), (1.0, 2.0), (-400.0, -0.5)])
def test_polar_jacobian_vs_finite_differences(rel):
    rel = np.array(rel)
    h = 1e-6 * max(1.0, float(np.hypot(*rel)))
    num = np.zeros((2, 2))
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        dz = polar_measurement(rel + e) - polar_measurement(rel - e)
        dz[1] = wrap_pi(float(dz[1]))
        num[:, k] = dz / (2 * h)
    np.testing.assert_allclose(polar_jacobian(rel), num, rtol=1e-6, atol=1e-10)


def test_polar_jacobian_finite_at_zero():
    jac = polar_jacobian(np.zeros(2), r_floor=1.0)
    assert np.all(np.isfinite(jac))


# ---------------------------------------------------------------------- angles
@pytest.mark.parametrize(
    ("a", "expected"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),  # the interval is (-pi, pi]
        (3 * math.pi, math.pi),
        (-3 * math.pi, math.pi),
        (2 * math.pi, 0.0),
        (math.pi + 0.1, -math.pi + 0.1),
        (-math.pi - 0.1, math.pi - 0.1),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_pi_values(a, expected):
    assert wrap_pi(a) == pytest.approx(expected, abs=1e-12)
    assert float(wrap_pi_array(np.array([a]))[0]) == pytest.approx(expected, abs=1e-12)
