"""The decision problem: predictions, the tracking objective and its gradient (log of the
Fisher information over waypoints 2..H+1), the threats of the collision cone, the
avoidance-only problem. Waypoints recomputed independently with repeated uav_step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from policy_problems import DT, NORTH, ZONE_ABEAM, ZONE_AHEAD, H, centre_at, make_problem, waypoints

from companion.estimation import RadarModel
from companion.guidance.policies import escape_control
from companion.guidance.problem import build_avoidance, build_problem
from companion.testing.numeric import central_gradient
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import TargetEstimate, UAVState, Zone


def test_build_problem_predictions():
    uav = UAVState(10.0, 20.0, 20.0, 0.3)
    est = TargetEstimate(2.0, np.array([100.0, 200.0, 3.0, -4.0]), np.eye(4))
    zone = Zone(4, 50.0, 60.0, 10.0, 20.0, vel_north=-1.0, vel_east=2.0, time=1.0)
    far = Zone(5, 5000.0, 0.0, 10.0, 20.0)
    pb = build_problem(4.0, uav, est, [zone, far], dt=0.5, horizon=3, limits=LIM,
                       radar=RadarModel(), sensor_range=1000.0)
    for i in range(5):
        t = 4.0 + 0.5 * i
        np.testing.assert_allclose(pb.target_positions[i],
                                   [100.0 + 3.0 * (t - 2.0), 200.0 - 4.0 * (t - 2.0)])
    assert [zt.zone.zone_id for zt in pb.zones] == [4]  # out of sensor range dropped
    for i in range(5):
        np.testing.assert_allclose(pb.zones[0].centres[i], centre_at(zone, 4.0 + 0.5 * i))
    assert pb.bounds == [(-3.0, 3.0)] * 3 + [(-LIM.bank_max, LIM.bank_max)] * 3


def _paper_log_objective(uav, plan, targets, sr, sp):
    """log sum_i |G_i| over waypoints 2..H+1, (9)-(11) as printed, plain loop."""
    wp = waypoints(uav, plan)
    g = np.zeros((2, 2))
    total = 0.0
    for i in range(2, plan.shape[1] + 2):
        x, y = targets[i] - wp[i]
        r2 = x * x + y * y
        dgr = np.array([[x * x, x * y], [x * y, y * y]]) / r2
        dgp = np.array([[y * y, -x * y], [-x * y, x * x]]) / r2**2
        g = g + (4 / r2 + 1 / (r2 * sr**2)) * dgr + dgp / (r2 * sp**2)
        total += float(np.linalg.det(g))
    return math.log(total)


@pytest.mark.parametrize("horizon", [1, 5, 8])
def test_problem_tracking_value_is_log_objective_over_waypoints_2_to_h_plus_1(horizon):
    radar = RadarModel(sigma_r=0.02, sigma_phi=3e-4, r_floor=0.0)
    uav = UAVState(-200.0, -100.0, 20.0, 1.2)
    pb = make_problem(uav, (0.0, 0.0), [], tgt_vel=(2.0, 15.0), horizon=horizon, radar=radar)
    rng = np.random.default_rng(horizon)
    plan = np.vstack([rng.uniform(-3, 3, horizon), rng.uniform(-0.6, 0.6, horizon)])
    targets = np.array([[2.0 * i * DT, 15.0 * i * DT] for i in range(horizon + 2)])
    ref = _paper_log_objective(uav, plan, targets, 0.02, 3e-4)
    assert pb.tracking_value(np.concatenate(plan)) == pytest.approx(ref, rel=1e-9, abs=1e-9)
    assert pb.tracking(np.concatenate(plan))[0] == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_problem_tracking_gradient_vs_finite_differences():
    pb = make_problem(UAVState(-200.0, -100.0, 20.0, 1.2), (0.0, 0.0), [], tgt_vel=(0.0, 15.0))
    rng = np.random.default_rng(2)
    z = np.concatenate([rng.uniform(-1.0, 1.0, H), rng.uniform(-0.4, 0.4, H)])
    val, grad = pb.tracking(z)[:2]
    assert val == pytest.approx(pb.tracking_value(z))
    num = central_gradient(pb.tracking_value, z)
    np.testing.assert_allclose(grad, num, rtol=1e-4, atol=1e-6 * np.abs(num).max())


def test_threats_are_zones_whose_cone_holds_the_velocity_most_imminent_first():
    near = Zone(7, 400.0, 0.0, 50.0, 100.0)
    far = Zone(8, 900.0, 20.0, 50.0, 100.0)
    pb = make_problem(NORTH, (0.0, 500.0), [far, near, ZONE_ABEAM])
    ids = [zt.zone.zone_id for _, zt in pb.threats()]
    assert ids == [7, 8]
    times = [t for t, _ in pb.threats()]
    assert times[0] == pytest.approx((400.0 - 100.0) / 20.0)  # boundary at 300 m, 20 m/s


def test_threat_of_a_moving_zone_uses_relative_velocity():
    crossing = Zone(3, 200.0, 150.0, 20.0, 50.0, vel_east=-20.0)  # moves into the path
    pb = make_problem(NORTH, (0.0, 500.0), [crossing])
    assert [zt.zone.zone_id for _, zt in pb.threats()] == [3]
    fleeing = Zone(3, 200.0, 0.0, 20.0, 50.0, vel_east=40.0)  # crosses out of the way
    pb = make_problem(NORTH, (0.0, 500.0), [fleeing])
    assert pb.threats() == []


def test_avoidance_problem_has_the_threats_and_escape_of_the_full_problem():
    zones = [ZONE_AHEAD, ZONE_ABEAM]
    full = make_problem(NORTH, (600.0, 0.0), zones)
    bare = build_avoidance(0.0, NORTH, zones, dt=DT, horizon=H, limits=LIM)
    assert [zt.zone.zone_id for _, zt in bare.threats()] == [1]
    assert [t for t, _ in bare.threats()] == [t for t, _ in full.threats()]
    z_full, d_full = escape_control(full, full.threats()[0][1])
    z_bare, d_bare = escape_control(bare, bare.threats()[0][1])
    np.testing.assert_array_equal(z_full, z_bare)
    assert d_full == d_bare
