"""The exact planner model (``guidance.model: exact``): bank and acceleration held over
each step, closed-form arcs, and the derivatives the optimisers use.

References: a fine Runge-Kutta integration of the continuous kinematics written here,
central finite differences, and the simulator's own vehicle dynamics
(``sim_autopilot/dynamics.py``, midpoint rule at 50 Hz).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.maths import adjoint
from companion.maths.arcs import exact_steps, next_speed
from companion.maths.exact_step import G, exact_step
from companion.maths.models import kinematics
from companion.maths.trajectory import arc_batch, arc_points, rollout, rollout_batch
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import UAVState
from sim_autopilot.vehicle.kinematic import KinematicDynamics

LO, HI = LIM.speed_min, LIM.speed_max


def _fly(v0: float, a: float, b: float, tau: float, n: int = 4000) -> tuple[complex, float,
                                                                          float]:
    """RK4 of dn/dt = v cos th, de/dt = v sin th, dth/dt = b / v, dv/dt = a until the limit
    it heads for (a speed already beyond it is held), from the origin heading north."""
    a_eff = 0.0 if (a > 0 and v0 >= HI) or (a < 0 and v0 <= LO) else a
    t_hit = math.inf if a_eff == 0.0 else ((HI if a_eff > 0 else LO) - v0) / a_eff

    def speed(t: float) -> float:
        return v0 + a_eff * min(t, t_hit)

    def f(t: float, y: np.ndarray) -> np.ndarray:
        v = speed(t)
        return np.array([v * math.cos(y[2]), v * math.sin(y[2]), b / v])

    # integrate the two smooth pieces separately so RK4 keeps its order
    y = np.zeros(3)
    edges = [0.0, min(t_hit, tau), tau] if t_hit < tau else [0.0, tau]
    for t0, t1 in itertools.pairwise(edges):
        h = (t1 - t0) / n
        t = t0
        for _ in range(n):
            k1 = f(t, y)
            k2 = f(t + h / 2, y + h / 2 * k1)
            k3 = f(t + h / 2, y + h / 2 * k2)
            k4 = f(t + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += h
    return complex(y[0], y[1]), float(y[2]), speed(tau)


STEP_CASES = [
    (20.0, 0.0, 0.0, 1.0),  # straight, constant speed
    (20.0, 0.0, 6.0, 1.0),  # circular arc
    (20.0, 2.0, 6.0, 1.0),  # accelerating turn (a log spiral)
    (20.0, -3.0, -6.87, 2.0),  # decelerating turn, full bank the other way
    (28.0, 3.0, 6.87, 1.0),  # reaches speed_max within the step
    (13.0, -3.0, 4.0, 1.0),  # reaches speed_min within the step
    (31.0, 3.0, 3.0, 1.0),  # already above the limit: held
    (20.0, 1e-9, 1e-9, 1.0),  # the series branch
    (15.0, 0.5, 6.87, 10.0),  # a long step turning several radians
]


@pytest.mark.parametrize(("v0", "a", "b", "tau"), STEP_CASES)
def test_a_step_is_the_integral_of_the_continuous_kinematics(v0, a, b, tau) -> None:
    s = exact_steps(v0, a, b, tau, LO, HI)
    move, turn, v1 = _fly(v0, a, b, tau)
    assert abs(complex(s.move) - move) < 1e-7 * max(1.0, v0 * tau)
    assert float(s.turn) == pytest.approx(turn, abs=1e-9)
    assert float(s.speed) == pytest.approx(v1, abs=1e-12)
    assert float(s.speed) == next_speed(v0, a, tau, LO, HI)


@pytest.mark.parametrize(("v0", "a", "b", "tau"), STEP_CASES)
def test_the_scalar_step_is_the_array_step(v0, a, b, tau) -> None:
    """The optimisers' scalar pass (exact_step) computes what the arrays do."""
    s = exact_steps(v0, a, b, tau, LO, HI)
    move, turn, speed, dm, dtn, dsp = exact_step(v0, a, b, tau, LO, HI)
    assert abs(move - complex(s.move)) < 1e-12 * max(1.0, abs(move))
    assert (turn, speed) == (pytest.approx(float(s.turn), abs=1e-14), float(s.speed))
    np.testing.assert_allclose(dm, s.d_move, atol=1e-12)
    np.testing.assert_allclose(dtn, s.d_turn, atol=1e-14)
    np.testing.assert_allclose(dsp, s.d_speed, atol=1e-14)


def test_a_constant_speed_step_is_the_circular_arc() -> None:
    v, b, tau = 18.0, G * math.tan(0.5), 1.5
    w = b / v
    arc = 2 * v / w * math.sin(w * tau / 2) * complex(math.cos(w * tau / 2), math.sin(w * tau / 2))
    assert abs(complex(exact_steps(v, 0.0, b, tau, LO, HI).move) - arc) < 1e-12


@pytest.mark.parametrize(("v0", "a", "b", "tau"), [*STEP_CASES[:-1], (20.0, 0.0, 1e-7, 1.0),
                                                  (20.0, 1e-7, 0.0, 1.0)])
def test_step_partials_match_central_differences(v0, a, b, tau) -> None:
    s = exact_steps(v0, a, b, tau, LO, HI)
    assert s.d_move is not None and s.d_turn is not None and s.d_speed is not None
    x = np.array([v0, a, b])
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1e-6
        p = exact_steps(*(x + e), tau, LO, HI, grad=False)
        m = exact_steps(*(x - e), tau, LO, HI, grad=False)
        assert abs((p.move - m.move) / 2e-6 - s.d_move[k]) < 1e-6 * max(1.0, abs(s.d_move[k]))
        assert (p.turn - m.turn) / 2e-6 == pytest.approx(s.d_turn[k], abs=1e-6)
        assert (p.speed - m.speed) / 2e-6 == pytest.approx(s.d_speed[k], abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(v0=st.floats(1e-3, 60.0), a=st.floats(-3.0, 3.0), phi=st.floats(-1.2, 1.2),
       tau=st.floats(0.0, 60.0))
def test_steps_and_partials_are_finite_for_any_control(v0, a, phi, tau) -> None:
    s = exact_steps(v0, a, G * math.tan(phi), tau, LO, HI)
    for arr in (s.move, s.turn, s.speed, s.d_move, s.d_turn, s.d_speed):
        assert np.all(np.isfinite(arr))
    assert float(s.speed) > 0.0


CASES = [
    (UAVState(0.0, 0.0, 20.0, 0.3), [1.0, -0.5, 0.3, 0.0, 2.0], [0.2, -0.4, 0.6, 0.1, -0.1]),
    (UAVState(-300.0, 120.0, 14.0, 2.5), [3.0, 3.0, -3.0, -3.0, 3.0], [0.61] * 5),
    (UAVState(50.0, 50.0, 29.0, -1.0), [3.0, -1.0, 0.5], [-0.61, 0.0, 0.61]),
    (UAVState(0.0, 0.0, 20.0, 0.0), [0.0] * 4, [0.0] * 4),  # straight flight
]


def _z(accel: list[float], bank: list[float]) -> np.ndarray:
    return np.array([*accel, *bank], dtype=float)


@pytest.mark.parametrize(("s0", "accel", "bank"), CASES)
def test_rollout_jacobian_matches_central_differences(s0, accel, bank) -> None:
    z = _z(accel, bank)
    ro = rollout(s0, z, 1.0, LIM, model="exact")
    assert ro.d_positions is not None and ro.d_speeds is not None and ro.d_courses is not None
    assert np.all(np.isfinite(ro.d_positions))
    for k in range(z.size):
        e = np.zeros(z.size)
        e[k] = 1e-6
        p = rollout(s0, z + e, 1.0, LIM, False, "exact")
        m = rollout(s0, z - e, 1.0, LIM, False, "exact")
        np.testing.assert_allclose((p.positions - m.positions) / 2e-6, ro.d_positions[..., k],
                                   atol=1e-5)
        np.testing.assert_allclose((p.speeds - m.speeds) / 2e-6, ro.d_speeds[:, k], atol=1e-6)
        np.testing.assert_allclose((p.courses - m.courses) / 2e-6, ro.d_courses[:, k],
                                   atol=1e-6)


@pytest.mark.parametrize(("s0", "accel", "bank"), CASES)
def test_adjoint_gradient_matches_central_differences(s0, accel, bank) -> None:
    z = _z(accel, bank)
    h = len(accel)
    target = [[s0.north + 180.0 + 12.0 * i, s0.east - 90.0 + 4.0 * i] for i in range(h + 2)]

    def value(zz: np.ndarray) -> float:
        return adjoint.tracking_value_and_grad(s0.north, s0.east, s0.speed, s0.course,
                                               zz.tolist(), 1.0, LO, HI, target, 0.02, 1e-3,
                                               5.0, False, "exact")[0]

    v, grad = adjoint.tracking_value_and_grad(s0.north, s0.east, s0.speed, s0.course,
                                              z.tolist(), 1.0, LO, HI, target, 0.02, 1e-3,
                                              5.0, True, "exact")
    assert v == pytest.approx(value(z))
    num = [(value(z + e) - value(z - e)) / 2e-6 for e in np.eye(z.size) * 1e-6]
    assert np.all(np.isfinite(grad))
    np.testing.assert_allclose(grad, num, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(("s0", "accel", "bank"), CASES)
def test_the_adjoint_path_is_the_rollout(s0, accel, bank) -> None:
    z = _z(accel, bank)
    ro = rollout(s0, z, 1.0, LIM, False, "exact")
    path = adjoint.forward(s0.north, s0.east, s0.speed, s0.course, z.tolist(), 1.0, LO, HI,
                           "exact")
    np.testing.assert_allclose(np.c_[path.px, path.py], ro.positions, atol=1e-9)
    np.testing.assert_allclose(path.v, ro.speeds, atol=1e-12)


def test_each_control_moves_the_next_waypoint() -> None:
    """Unlike (1) as printed, u_0 moves p_1: the bank acts at once."""
    s0, z = CASES[0][0], _z(*CASES[0][1:])
    ro = rollout(s0, z, 1.0, LIM, model="exact")
    paper = rollout(s0, z, 1.0, LIM)
    assert ro.d_positions is not None and paper.d_positions is not None
    assert np.abs(ro.d_positions[1, :, 5]).max() > 1.0  # d p_1 / d phi_0
    assert np.abs(paper.d_positions[1]).max() == 0.0


@pytest.mark.parametrize(("s0", "accel", "bank"), CASES[:3])
def test_arc_points_end_on_the_waypoints_and_their_jacobian_matches(s0, accel, bank) -> None:
    z = _z(accel, bank)
    ro = rollout(s0, z, 1.0, LIM, model="exact")
    arcs = arc_points(ro, z, 1.0, 4)
    assert arcs.d_points is not None
    np.testing.assert_allclose(arcs.points[:, -1], ro.positions[1:], atol=1e-9)
    for k in range(z.size):
        e = np.zeros(z.size)
        e[k] = 1e-6
        p = arc_points(rollout(s0, z + e, 1.0, LIM, False, "exact"), z + e, 1.0, 4, False)
        m = arc_points(rollout(s0, z - e, 1.0, LIM, False, "exact"), z - e, 1.0, 4, False)
        np.testing.assert_allclose((p.points - m.points) / 2e-6, arcs.d_points[..., k],
                                   atol=1e-5)


def test_the_batches_agree_with_the_single_plan_versions() -> None:
    s0 = UAVState(10.0, -20.0, 19.0, 0.7)
    rng = np.random.default_rng(5)
    plans = np.concatenate([rng.uniform(-3, 3, (6, 5)), rng.uniform(-0.61, 0.61, (6, 5))], 1)
    pos, v, th = rollout_batch(s0, plans[:, :5], plans[:, 5:], 1.0, LIM, "exact")
    pts, _ = arc_batch(pos, v, th, plans[:, 5:], 1.0, 3, accel=plans[:, :5], limits=LIM,
                       model="exact")
    for k, z in enumerate(plans):
        ro = rollout(s0, z, 1.0, LIM, False, "exact")
        np.testing.assert_allclose(pos[k], ro.positions, atol=1e-9)
        np.testing.assert_allclose(pts[k], arc_points(ro, z, 1.0, 3, False).points, atol=1e-9)
    one = kinematics(s0.north, s0.east, s0.speed, s0.course, plans[:, 0], plans[:, 5], 1.0, LIM,
                     "exact")
    np.testing.assert_allclose(np.c_[one[0], one[1]], pos[:, 1], atol=1e-9)


def _flown(s0: UAVState, z: np.ndarray, dt: float) -> np.ndarray:
    """The simulator's vehicle (ideal response, midpoint rule at 50 Hz) flying the plan as
    the companion commands it: the bank, and the airspeed clamp(v + a T) at rate |a|."""
    h = z.size // 2
    veh = KinematicDynamics(s0, LIM)
    out = [veh.state.position]
    for j in range(h + 1):
        a, phi = (z[j], z[h + j]) if j < h else (0.0, 0.0)
        veh.command_bank(phi)
        veh.command_speed(min(max(veh.airspeed + a * dt, LO), HI), abs(a))
        for _ in range(round(dt * 50)):
            veh.step(0.02)
        out.append(veh.state.position)
    return np.array(out)


def test_the_exact_model_is_where_the_simulator_flies() -> None:
    """At full bank the paper's waypoints lag the flown ones by metres (3.4 m at p_1,
    6.7 m at p_2, 14.8 m at p_6); the exact model's agree to the integration error of
    the simulator's 50 Hz midpoint rule (printed: the measured gaps)."""
    s0 = UAVState(0.0, 0.0, 15.0, 0.0)
    full = LIM.bank_max
    for accel in (0.0, 2.0):
        z = _z([accel] * 5, [full] * 5)
        flown = _flown(s0, z, 1.0)
        gaps = {}
        for model in ("paper", "exact"):
            ro = rollout(s0, z, 1.0, LIM, False, model)
            gaps[model] = np.hypot(*(ro.positions - flown).T)
        print(f"accel {accel}: paper gap p1..p6 {np.round(gaps['paper'][1:], 3)}, "
              f"exact {np.format_float_scientific(gaps['exact'].max(), 2)} m")
        assert gaps["exact"].max() < 5e-3
        assert gaps["paper"][1] > 2.0 and gaps["paper"][2] > 5.0
