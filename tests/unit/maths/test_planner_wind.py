"""The planner in a wind: air-relative kinematics plus the wind's drift, airspeed limits.

The reference flight is the simulator's vehicle (``sim_autopilot/dynamics.py``), which
flies through moving air; zero wind must leave every prediction exactly as it was.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance.problem import build_problem
from companion.maths import adjoint
from companion.maths.airspeed import airspeed_setpoint
from companion.maths.models import air_relative, kinematics
from companion.maths.trajectory import arc_batch, arc_points, rollout, rollout_batch
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import TargetEstimate, UAVState
from sim_autopilot.vehicle.kinematic import KinematicDynamics

WIND = (-4.0, 6.0)  # blowing south-east
MODELS = ("paper", "exact")
Z = np.array([1.0, -2.0, 0.5, 0.0, 2.0, 0.61, 0.3, -0.61, 0.0, 0.2])


def _ground(air: UAVState, wind: tuple[float, float]) -> UAVState:
    vn = air.speed * math.cos(air.course) + wind[0]
    ve = air.speed * math.sin(air.course) + wind[1]
    return UAVState(air.north, air.east, math.hypot(vn, ve), math.atan2(ve, vn))


def test_the_air_relative_state_is_the_ground_velocity_less_the_wind() -> None:
    air = UAVState(5.0, -3.0, 21.0, 0.8)
    back = air_relative(_ground(air, WIND), WIND)
    assert (back.speed, back.course) == (pytest.approx(21.0), pytest.approx(0.8))
    s = UAVState(0.0, 0.0, 20.0, 1.0)
    assert air_relative(s, (0.0, 0.0)) is s


@pytest.mark.parametrize("model", MODELS)
def test_zero_wind_gives_exactly_the_calm_predictions(model) -> None:
    s0 = UAVState(10.0, 20.0, 19.0, 0.4)
    calm = rollout(s0, Z, 1.0, LIM, True, model)
    still = rollout(s0, Z, 1.0, LIM, True, model, (0.0, 0.0))
    for a, b in ((calm.positions, still.positions), (calm.d_positions, still.d_positions)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(arc_points(calm, Z, 1.0, 3).points,
                                  arc_points(still, Z, 1.0, 3).points)
    p0 = adjoint.forward(10.0, 20.0, 19.0, 0.4, Z.tolist(), 1.0, 12.0, 30.0, model)
    p1 = adjoint.forward(10.0, 20.0, 19.0, 0.4, Z.tolist(), 1.0, 12.0, 30.0, model, (0.0, 0.0))
    assert (p0.px, p0.py) == (p1.px, p1.py)
    assert airspeed_setpoint(s0, 1.5, LIM, 1.0, (0.0, 0.0)) == pytest.approx(20.5, abs=1e-12)


def _flown(air: UAVState, z: np.ndarray, wind: tuple[float, float]) -> np.ndarray:
    """The simulator's vehicle in the wind, commanded as the companion does (the airspeed
    setpoint from the ground state and the wind estimate, at rate |a|), at 50 Hz."""
    h = z.size // 2
    veh = KinematicDynamics(air, LIM)
    veh.set_wind(*wind)
    out = [veh.state.position]
    for j in range(h + 1):
        a, phi = (z[j], z[h + j]) if j < h else (0.0, 0.0)
        veh.command_bank(phi)
        veh.command_speed(airspeed_setpoint(veh.state, a, LIM, 1.0, wind), abs(a))
        for _ in range(50):
            veh.step(0.02)
        out.append(veh.state.position)
    return np.array(out)


def test_the_exact_model_in_the_wind_is_where_the_simulator_flies() -> None:
    air = UAVState(0.0, 0.0, 18.0, 0.3)
    flown = _flown(air, Z, WIND)
    ground = _ground(air, WIND)
    ro = rollout(ground, Z, 1.0, LIM, False, "exact", WIND)
    assert np.hypot(*(ro.positions - flown).T).max() < 1e-3
    calm_plan = rollout(ground, Z, 1.0, LIM, False, "exact")
    assert np.hypot(*(calm_plan.positions - flown).T).max() > 10.0  # the wind matters


def test_the_speed_limits_bind_the_airspeed_not_the_ground_speed() -> None:
    """A 10 m/s tailwind at airspeed 29 under full acceleration: the airspeed stops at 30
    m/s, the UAV covers 40 m per second over the ground."""
    s0 = UAVState(0.0, 0.0, 39.0, 0.0)
    wind = (10.0, 0.0)
    for model in MODELS:
        ro = rollout(s0, np.array([3.0, 3.0, 0.0, 0.0]), 1.0, LIM, False, model, wind)  # type: ignore[arg-type]
        assert ro.speeds[-1] == pytest.approx(30.0)
        assert ro.positions[-1, 0] - ro.positions[-2, 0] == pytest.approx(40.0)
    assert airspeed_setpoint(s0, 3.0, LIM, 1.0, wind) == pytest.approx(30.0)
    # a headwind: the same airspeed demand, whatever the ground speed
    assert airspeed_setpoint(UAVState(0.0, 0.0, 10.0, 0.0), 2.0, LIM, 1.0, (-10.0, 0.0)) == (
        pytest.approx(22.0))


@pytest.mark.parametrize("model", MODELS)
def test_the_gradient_in_the_wind_matches_central_differences(model) -> None:
    target = [[200.0 + 10.0 * i, -50.0 + 6.0 * i] for i in range(7)]

    def value(z: np.ndarray) -> tuple[float, list[float]]:
        path = adjoint.forward(0.0, 0.0, 20.0, 0.5, z.tolist(), 1.0, 12.0, 30.0, model, WIND)
        v, pxb, pyb = adjoint.information(path, target, 0.02, 1e-3, 5.0)
        return v, adjoint.backward(path, pxb, pyb)

    grad = value(Z)[1]
    num = [(value(Z + e)[0] - value(Z - e)[0]) / 2e-6 for e in np.eye(Z.size) * 1e-6]
    np.testing.assert_allclose(grad, num, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("model", MODELS)
def test_every_rollout_drifts_the_same_way(model) -> None:
    """The scalar path, the rollout, the batches and one-step kinematics agree in a wind;
    the path's velocity is the ground velocity."""
    s0 = UAVState(0.0, 0.0, 20.0, 0.5)
    ro = rollout(s0, Z, 1.0, LIM, False, model, WIND)
    path = adjoint.forward(0.0, 0.0, 20.0, 0.5, Z.tolist(), 1.0, 12.0, 30.0, model, WIND)
    np.testing.assert_allclose(np.c_[path.px, path.py], ro.positions, atol=1e-9)
    assert path.velocity(0) == (pytest.approx(20.0 * math.cos(0.5)),
                                pytest.approx(20.0 * math.sin(0.5)))
    plans = Z[None, :]
    pos, v, th = rollout_batch(s0, plans[:, :5], plans[:, 5:], 1.0, LIM, model, WIND)
    np.testing.assert_allclose(pos[0], ro.positions, atol=1e-9)
    pts, _ = arc_batch(pos, v, th, plans[:, 5:], 1.0, 3, accel=plans[:, :5], limits=LIM,
                       model=model, wind=WIND)
    np.testing.assert_allclose(pts[0], arc_points(ro, Z, 1.0, 3, False).points, atol=1e-9)
    air = air_relative(s0, WIND)
    one = kinematics(air.north, air.east, air.speed, air.course, Z[0], Z[5], 1.0, LIM, model,
                     WIND)
    np.testing.assert_allclose([float(one[0]), float(one[1])], ro.positions[1], atol=1e-9)


def test_the_decision_problem_plans_in_its_wind_and_model() -> None:
    uav = UAVState(0.0, 0.0, 20.0, 0.0)
    target = TargetEstimate(0.0, np.array([300.0, 100.0, 5.0, 0.0]), np.eye(4))
    pb = build_problem(0.0, uav, target, [], dt=1.0, horizon=5, limits=LIM, radar=RadarModel(),
                       model="exact", wind=WIND)
    np.testing.assert_array_equal(pb.rollout(Z, False).positions,
                                  rollout(uav, Z, 1.0, LIM, False, "exact", WIND).positions)
    path = pb.path(Z)
    assert path.wind == WIND and path.steps is not None
    calm = build_problem(0.0, uav, target, [], dt=1.0, horizon=5, limits=LIM, radar=RadarModel())
    assert calm.model == "paper" and calm.wind == (0.0, 0.0)
    bad = build_problem(0.0, uav, target, [], dt=1.0, horizon=5, limits=LIM, radar=RadarModel(),
                        wind=(math.nan, 1.0))
    assert bad.wind == (0.0, 0.0)
