"""Decision problem and the four policies: none, penalty (15)-(16), hierarchical
(17)-(19) and constrained. Predicted waypoints are recomputed independently with
repeated uav_step; distances with plain hypot / the ellipse equation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance import GuidanceConfig, GuidanceCore
from companion.guidance.policies import (
    POLICIES,
    ConstrainedParams,
    ConstrainedPolicy,
    HierarchicalPolicy,
    PenaltyParams,
    PenaltyPolicy,
    TrackingPolicy,
    escape_control,
    look_ahead,
)
from companion.guidance.problem import DecisionProblem, build_avoidance, build_problem
from companion.maths.models import uav_step
from companion.testing.numeric import central_gradient
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import (
    Control,
    Mode,
    RadarMeasurement,
    TargetEstimate,
    UAVState,
    Zone,
)

TRACK, AVOID, COAST = Mode.TRACK, Mode.AVOID, Mode.COAST

H = 5
DT = 1.0

# The geometries below are built for a 150 m penalty length scale.
TEST_PENALTY = PenaltyParams(alpha=4.0, c1=1.0, c2=4.0, scale=150.0)


def make_problem(uav: UAVState, tgt_pos, zones, tgt_vel=(0.0, 0.0), t=0.0,
                 horizon=H, radar=None, margin=0.0) -> DecisionProblem:
    est = TargetEstimate(t, np.array([*tgt_pos, *tgt_vel], float), np.eye(4) * 25.0)
    return build_problem(t, uav, est, zones, dt=DT, horizon=horizon, limits=LIM,
                         radar=radar or RadarModel(), margin=margin)


def waypoints(uav: UAVState, plan: np.ndarray) -> np.ndarray:
    """p_0 .. p_{H+1} under the plan (rows a, phi), by repeated uav_step."""
    states = [uav]
    for j in range(plan.shape[1]):
        states.append(uav_step(states[-1], Control(plan[0, j], plan[1, j]), DT, LIM))
    states.append(uav_step(states[-1], Control(0.0, 0.0), DT, LIM))
    return np.array([[s.north, s.east] for s in states])


def centre_at(zone: Zone, t: float) -> np.ndarray:
    return np.array([zone.north + zone.vel_north * (t - zone.time),
                     zone.east + zone.vel_east * (t - zone.time)])


def assert_within_limits(decision, horizon=H):
    assert math.isfinite(decision.control.accel) and math.isfinite(decision.control.bank)
    assert abs(decision.control.accel) <= LIM.accel_max + 1e-12
    assert abs(decision.control.bank) <= LIM.bank_max + 1e-12
    assert decision.plan.shape == (2, horizon)
    assert np.all(np.isfinite(decision.plan))
    assert np.all(np.abs(decision.plan[0]) <= LIM.accel_max + 1e-9)
    assert np.all(np.abs(decision.plan[1]) <= LIM.bank_max + 1e-9)
    assert decision.control.accel == pytest.approx(decision.plan[0, 0])
    assert decision.control.bank == pytest.approx(decision.plan[1, 0])


NORTH = UAVState(0.0, 0.0, 20.0, 0.0)
ZONE_AHEAD = Zone(1, 300.0, 0.0, 80.0, 150.0)  # in the cone of a north-bound UAV
ZONE_ABEAM = Zone(2, 0.0, 400.0, 80.0, 150.0)  # due east: perpendicular -> clear


# ------------------------------------------------------------------ the problem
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


# ------------------------------------------------------------------- 'none'
def test_tracking_policy_ignores_obstacles():
    tgt = (600.0, 0.0)  # target beyond the zone
    with_zone = TrackingPolicy().decide(make_problem(NORTH, tgt, [ZONE_AHEAD]))
    without = TrackingPolicy().decide(make_problem(NORTH, tgt, []))
    assert with_zone.mode == TRACK
    assert with_zone.control == without.control
    np.testing.assert_array_equal(with_zone.plan, without.plan)
    assert with_zone.threats == (1,)  # reported, but not acted upon
    assert_within_limits(with_zone)


def test_tracking_policy_improves_the_objective_over_its_starts():
    pb = make_problem(UAVState(-200.0, -100.0, 20.0, math.pi / 2), (0.0, 0.0), [],
                      tgt_vel=(0.0, 15.0))
    d = TrackingPolicy().decide(pb)
    z = np.concatenate(d.plan)
    assert d.objective == pytest.approx(pb.tracking_value(z))
    for frac in (0.0, 1.0, -1.0, 0.5, -0.5):
        start = np.concatenate([np.zeros(H), np.full(H, frac * LIM.bank_max)])
        assert d.objective >= pb.tracking_value(start) - 1e-9


# ----------------------------------------------------------------- hierarchical
def _p2_distance(uav: UAVState, u: Control, centre: np.ndarray) -> float:
    s2 = uav_step(uav_step(uav, u, DT, LIM), Control(0.0, 0.0), DT, LIM)
    return float(math.hypot(s2.north - centre[0], s2.east - centre[1]))


def test_hierarchical_escapes_when_velocity_in_cone():
    pb = make_problem(NORTH, (600.0, 0.0), [ZONE_AHEAD])
    d = HierarchicalPolicy().decide(pb)
    assert d.mode == AVOID and d.threats == (1,)
    assert_within_limits(d)
    c = centre_at(ZONE_AHEAD, 2 * DT)
    chosen = _p2_distance(NORTH, d.control, c)
    straight = _p2_distance(NORTH, Control(0.0, 0.0), c)
    assert chosen > straight + 1.0
    assert d.objective == pytest.approx(chosen)
    # (19) is maximised: no control on a fine grid does noticeably better
    best = max(_p2_distance(NORTH, Control(a, p), c)
               for a in np.linspace(-3, 3, 25)
               for p in np.linspace(-LIM.bank_max, LIM.bank_max, 161))
    assert chosen >= best - 0.05
    # the rest of the plan is level flight
    np.testing.assert_array_equal(d.plan[:, 1:], 0.0)


def test_hierarchical_resumes_tracking_when_cone_is_clear():
    pb = make_problem(NORTH, (600.0, 300.0), [ZONE_ABEAM])
    assert pb.threats() == []
    d = HierarchicalPolicy().decide(pb)
    ref = TrackingPolicy().decide(pb)
    assert d.mode == TRACK and d.threats == ()
    assert d.control == ref.control
    assert_within_limits(d)


def test_hierarchical_escapes_from_predicted_centre_of_moving_zone():
    zone = Zone(9, 250.0, 120.0, 30.0, 60.0, vel_north=0.0, vel_east=-10.0)
    pb = make_problem(NORTH, (600.0, 0.0), [zone])
    assert pb.threats()  # relative velocity (20, 10) points at it
    static = Zone(9, 250.0, 120.0, 30.0, 60.0)
    assert make_problem(NORTH, (600.0, 0.0), [static]).threats() == []
    d = HierarchicalPolicy().decide(pb)
    assert d.mode == AVOID
    c2 = centre_at(zone, 2 * DT)
    chosen = _p2_distance(NORTH, d.control, c2)
    best = max(_p2_distance(NORTH, Control(a, p), c2)
               for a in np.linspace(-3, 3, 25)
               for p in np.linspace(-LIM.bank_max, LIM.bank_max, 161))
    assert chosen >= best - 0.05
    assert d.objective == pytest.approx(chosen)


def test_hierarchical_escapes_from_the_most_imminent_threat():
    near = Zone(7, 300.0, 20.0, 50.0, 100.0)
    far = Zone(8, 700.0, -300.0, 50.0, 380.0)
    pb = make_problem(NORTH, (0.0, 500.0), [far, near])
    assert [zt.zone.zone_id for _, zt in pb.threats()] == [7, 8]
    d = HierarchicalPolicy().decide(pb)
    assert d.threats == (7, 8)
    assert d.objective == pytest.approx(_p2_distance(NORTH, d.control, centre_at(near, 2.0)))


def test_escape_control_for_ellipse_maximises_normalised_distance():
    zone = Zone(5, 300.0, 0.0, 80.0, 200.0, minor_ratio=0.3, orientation=math.pi / 2)
    pb = make_problem(NORTH, (600.0, 0.0), [zone])
    z, dist = escape_control(pb, pb.zones[0])
    u = Control(z[0], z[H])

    def norm_dist(uu):
        s2 = uav_step(uav_step(NORTH, uu, DT, LIM), Control(0.0, 0.0), DT, LIM)
        rel = np.array([s2.north - 300.0, s2.east])
        # major axis east (orientation 90 deg): semi-axes 200 (east) and 60 (north)
        return 200.0 * math.hypot(rel[1] / 200.0, rel[0] / 60.0)

    assert dist == pytest.approx(norm_dist(u))
    best = max(norm_dist(Control(a, p)) for a in np.linspace(-3, 3, 13)
               for p in np.linspace(-LIM.bank_max, LIM.bank_max, 81))
    assert dist >= best - 0.5


# ------------------------------------------------------------------- penalty
def _straight_penalty_reference(start_north: float, prm: PenaltyParams, radius: float) -> float:
    """Straight, level flight north at 20 m/s toward a centre at (0, 0): every waypoint
    is in the cone; penalty C1 (1 - ((d - R)/scale)^6) for 0 < d - R < scale."""
    total = 0.0
    for i in range(2, H + 2):
        d = abs(start_north + 20.0 * i)
        gap = d - radius
        if gap <= 0:
            total += prm.c2 + (radius - d) / prm.scale
        elif gap < prm.scale:
            total += prm.c1 * (1.0 - (gap / prm.scale) ** 6)
    return total


def _penalty(pol: PenaltyPolicy, pb: DecisionProblem, z: np.ndarray) -> float:
    """sum_i f_obstacle from the public objective (15): (f_tracking - f_H) / alpha."""
    return (pb.tracking_value(z) - pol.objective(pb, z)[0]) / pol.params.alpha


def test_penalty_value_and_growth_as_waypoints_approach():
    prm = TEST_PENALTY
    zone = Zone(1, 0.0, 0.0, 50.0, 100.0)
    pol = PenaltyPolicy(prm)
    z0 = np.zeros(2 * H)
    values = []
    for start in (-360.0, -330.0, -300.0, -270.0):
        pb = make_problem(UAVState(start, 0.0, 20.0, 0.0), (0.0, 600.0), [zone])
        pen = _penalty(pol, pb, z0)
        assert pen == pytest.approx(_straight_penalty_reference(start, prm, 100.0), abs=1e-9)
        values.append(pen)
    assert values[0] < values[1] < values[2] < values[3]
    assert values[0] > 0.0


def test_penalty_inside_zone_is_c2_plus_depth():
    prm = TEST_PENALTY
    zone = Zone(1, 0.0, 0.0, 50.0, 100.0)
    pb = make_problem(UAVState(-200.0, 0.0, 20.0, 0.0), (0.0, 600.0), [zone])
    pen = _penalty(PenaltyPolicy(prm), pb, np.zeros(2 * H))
    assert pen == pytest.approx(_straight_penalty_reference(-200.0, prm, 100.0), abs=1e-9)
    assert pen > 4 * prm.c1  # waypoints inside cost more than any approach


def test_penalty_weights_alpha():
    zone = Zone(1, 0.0, 0.0, 50.0, 100.0)
    pb = make_problem(UAVState(-300.0, 0.0, 20.0, 0.0), (0.0, 600.0), [zone])
    z0 = np.zeros(2 * H)
    f1 = PenaltyPolicy(replace(TEST_PENALTY, alpha=1.0)).objective(pb, z0)[0]
    f3 = PenaltyPolicy(replace(TEST_PENALTY, alpha=3.0)).objective(pb, z0)[0]
    ref = _straight_penalty_reference(-300.0, TEST_PENALTY, 100.0)
    assert ref > 1.0
    assert pb.tracking_value(z0) - f1 == pytest.approx(ref, abs=1e-9)
    assert pb.tracking_value(z0) - f3 == pytest.approx(3.0 * ref, abs=1e-9)


def test_penalty_zero_outside_the_cone():
    zone = Zone(1, 0.0, 0.0, 50.0, 100.0)
    pol = PenaltyPolicy(TEST_PENALTY)
    z0 = np.zeros(2 * H)
    # flying east, 140 m north of the centre: close (gap 40 m < scale) but not in cone
    for uav in (UAVState(140.0, -300.0, 20.0, math.pi / 2),
                UAVState(-130.0, 0.0, 20.0, math.pi)):  # and flying away
        pb = make_problem(uav, (0.0, 600.0), [zone])
        f, g = pol.objective(pb, z0)
        tv, tg = pb.tracking(z0)[:2]
        assert f == pytest.approx(tv, abs=1e-12)  # penalty 0
        np.testing.assert_allclose(g, tg, rtol=1e-12, atol=1e-15)


def test_penalty_objective_gradient_vs_finite_differences():
    zone = Zone(1, 0.0, 0.0, 50.0, 100.0)
    pol = PenaltyPolicy(TEST_PENALTY)
    pb = make_problem(UAVState(-330.0, 5.0, 20.0, 0.0), (0.0, 600.0), [zone])
    z = np.concatenate([np.full(H, 0.5), np.full(H, 0.01)])
    assert _penalty(pol, pb, z) > 0
    _, grad = pol.objective(pb, z)
    num = np.zeros_like(z)
    for k in range(z.size):
        zp, zm = z.copy(), z.copy()
        zp[k] += 1e-6
        zm[k] -= 1e-6
        num[k] = (pol.objective(pb, zp)[0] - pol.objective(pb, zm)[0]) / 2e-6
    np.testing.assert_allclose(grad, num, rtol=1e-4, atol=1e-7)


def test_penalty_policy_modes_and_limits():
    pb = make_problem(NORTH, (600.0, 0.0), [ZONE_AHEAD])
    d = PenaltyPolicy(TEST_PENALTY).decide(pb)
    assert d.mode == AVOID and d.threats == (1,)
    assert_within_limits(d)
    pb = make_problem(NORTH, (600.0, 300.0), [ZONE_ABEAM])
    d = PenaltyPolicy(TEST_PENALTY).decide(pb)
    assert d.mode == TRACK
    assert_within_limits(d)


# ---------------------------------------------------------------- constrained
def test_constrained_keeps_every_waypoint_outside_grown_zone():
    zone = Zone(1, 250.0, 0.0, 50.0, 100.0)
    margin = 15.0
    pb = make_problem(NORTH, (600.0, 0.0), [zone], margin=margin)  # target beyond the zone
    blind = TrackingPolicy().decide(pb)
    wp_blind = waypoints(NORTH, blind.plan)
    assert np.min(np.hypot(*(wp_blind[2:] - [250.0, 0.0]).T)) < 100.0  # the blind plan enters
    d = ConstrainedPolicy().decide(pb)
    assert_within_limits(d)
    wp = waypoints(NORTH, d.plan)
    dist = np.hypot(*(wp[2:] - [250.0, 0.0]).T)
    assert np.all(dist >= 100.0 + margin - 0.05), dist
    assert d.mode == AVOID  # the velocity was in the cone at decision time


def test_constrained_ellipse_waypoints_outside_grown_ellipse():
    zone = Zone(1, 260.0, 0.0, 60.0, 160.0, minor_ratio=0.4, orientation=math.pi / 2)
    margin = 15.0
    pb = make_problem(NORTH, (600.0, 0.0), [zone], margin=margin)
    d = ConstrainedPolicy().decide(pb)
    assert_within_limits(d)
    wp = waypoints(NORTH, d.plan)[2:]
    rel = wp - [260.0, 0.0]
    # grown semi-axes: 175 along east (major), 64 + 15 = 79 along north
    rho = np.hypot(rel[:, 1] / 175.0, rel[:, 0] / 79.0)
    assert np.all(rho >= 1.0 - 1e-3), rho


def test_constrained_moving_zone_all_waypoints_clear():
    # 250 - 90 = 160 m to the grown boundary: within the 180 m reach
    zone = Zone(1, 0.0, 250.0, 40.0, 80.0, vel_north=0.0, vel_east=-10.0)
    margin = 10.0
    pb = make_problem(UAVState(0.0, 0.0, 20.0, math.pi / 2), (0.0, 700.0), [zone],
                      margin=margin)
    d = ConstrainedPolicy().decide(pb)
    wp = waypoints(pb.uav, d.plan)
    for i in range(2, H + 2):
        assert math.hypot(*(wp[i] - centre_at(zone, i * DT))) >= 80.0 + margin - 0.05


def test_constrained_fast_approaching_zone_is_respected():
    # The zone starts 340 m ahead and closes at 30 m/s; reach = 30 * 6 = 180 m and the
    # grown boundary is 340 - 115 = 225 m away, so _relevant() drops it.
    zone = Zone(1, 340.0, 0.0, 60.0, 100.0, vel_north=-30.0)
    margin = 15.0
    pb = make_problem(NORTH, (700.0, 0.0), [zone], margin=margin)

    def clearance(plan):
        wp = waypoints(NORTH, plan)
        return min(math.hypot(*(wp[i] - centre_at(zone, i * DT))) - (100.0 + margin)
                   for i in range(2, H + 2))

    # a feasible plan exists: full right bank throughout
    hard_right = np.vstack([np.zeros(H), np.full(H, LIM.bank_max)])
    assert clearance(hard_right) > 0.0
    d = ConstrainedPolicy().decide(pb)
    assert clearance(d.plan) >= -0.05


def test_constrained_falls_back_to_escape_when_infeasible():
    zone = Zone(1, 250.0, 0.0, 50.0, 100.0)
    uav = UAVState(240.0, 0.0, 20.0, 0.0)  # inside the danger zone
    pb = make_problem(uav, (600.0, 0.0), [zone])
    d = ConstrainedPolicy().decide(pb)
    assert d.mode == AVOID and d.threats == (1,)
    assert_within_limits(d)
    z_esc, clearance = look_ahead(pb)  # the constrained policy's escape by default
    assert d.control == Control(z_esc[0], z_esc[H])
    assert d.objective == pytest.approx(clearance)
    paper = ConstrainedPolicy(ConstrainedParams(escape="two-step")).decide(pb)
    z_two, dist = escape_control(pb, pb.zones[0])
    assert paper.control == Control(z_two[0], z_two[H])
    assert paper.objective == pytest.approx(dist)


def test_constrained_tracks_when_no_zone_is_reachable():
    pb = make_problem(NORTH, (600.0, 300.0), [Zone(1, -2000.0, 0.0, 50.0, 100.0)])
    d = ConstrainedPolicy().decide(pb)
    ref = TrackingPolicy().decide(pb)
    assert d.mode == TRACK and d.control == ref.control


def test_constrained_constraint_jacobian_vs_finite_differences():
    zone = Zone(1, 250.0, 30.0, 50.0, 100.0, minor_ratio=0.6, orientation=0.4,
                vel_east=-3.0)
    pb = make_problem(NORTH, (600.0, 0.0), [zone])
    pol = ConstrainedPolicy()
    z = np.concatenate([np.full(H, 0.4), np.linspace(-0.3, 0.3, H)])
    vals, jac = pol.constraints(pb, list(pb.zones), z)
    n = H + (H + 1) * pol.params.subpoints  # waypoints 2..H+1, then the arc points
    assert vals.shape == (n,) and jac.shape == (n, 2 * H)
    num = np.zeros_like(jac)
    for k in range(z.size):
        zp, zm = z.copy(), z.copy()
        zp[k] += 1e-6
        zm[k] -= 1e-6
        num[:, k] = (pol.constraints(pb, list(pb.zones), zp)[0]
                     - pol.constraints(pb, list(pb.zones), zm)[0]) / 2e-6
    np.testing.assert_allclose(jac, num, rtol=1e-5, atol=1e-8)


# --------------------------------------------------------------- all policies
@pytest.mark.parametrize("name", sorted(POLICIES))
@pytest.mark.parametrize("zones", [[], [ZONE_AHEAD], [ZONE_ABEAM, ZONE_AHEAD]])
def test_every_policy_returns_controls_within_limits(name, zones):
    pb = make_problem(UAVState(-50.0, 20.0, 25.0, 0.2), (600.0, 100.0), zones,
                      tgt_vel=(0.0, 5.0))
    d = POLICIES[name]().decide(pb)
    assert_within_limits(d)
    assert d.mode in (TRACK, AVOID)


def test_warm_start_is_used_and_clipped():
    pb = make_problem(NORTH, (600.0, 300.0), [])
    warm = np.concatenate([np.full(H, 10.0), np.full(H, 2.0)])  # out of bounds
    d = TrackingPolicy().decide(pb, warm)
    assert_within_limits(d)


# -------------------------------------------------------------- guidance core
def test_core_coasts_without_a_track():
    core = GuidanceCore(GuidanceConfig())
    d = core.decide(0.0, NORTH, [])
    assert d.mode == COAST and d.control == Control(0.0, 0.0)


def test_core_tracks_then_marks_stale_decisions_coast():
    cfg = GuidanceConfig(policy="hierarchical")
    core = GuidanceCore(cfg)
    core.on_radar(RadarMeasurement(0.0, 500.0, 0.3), NORTH)
    d = core.decide(0.0, NORTH, [])
    assert d.mode == TRACK
    assert_within_limits(d, cfg.horizon)
    assert math.isfinite(d.info_gain)
    late = core.decide(cfg.tracker.stale_after_s + 1.0, NORTH, [])
    assert late.mode == COAST
    assert_within_limits(late, cfg.horizon)
    # avoidance still wins over a stale track
    avoid = core.decide(cfg.tracker.stale_after_s + 2.0, NORTH, [ZONE_AHEAD])
    assert avoid.mode == AVOID


def _closest_approach_hits(uav_pos, vel_rel, centre, radius) -> bool:
    """Does the UAV, moving at vel_rel relative to the zone, pass inside the circle?"""
    q = np.asarray(uav_pos) - np.asarray(centre)
    vv = float(vel_rel @ vel_rel)
    t = 0.0 if vv == 0.0 else max(0.0, -float(q @ vel_rel) / vv)
    return float(np.hypot(*(q + t * vel_rel))) < radius


def test_penalty_matches_independent_reference_on_random_circle_problems():
    prm = TEST_PENALTY
    pol = PenaltyPolicy(prm)
    rng = np.random.default_rng(77)
    nonzero = 0
    for _ in range(60):
        uav = UAVState(0.0, 0.0, rng.uniform(12.0, 30.0), rng.uniform(-math.pi, math.pi))
        zones = []
        for k in range(2):
            r = rng.uniform(40.0, 150.0)
            dist = rng.uniform(0.5 * r, r + 250.0)
            ang = rng.uniform(-math.pi, math.pi)
            zones.append(Zone(k + 1, dist * math.cos(ang), dist * math.sin(ang), r / 2, r,
                              vel_north=rng.choice([0.0, 8.0]), vel_east=rng.choice([0.0, -6.0])))
        pb = make_problem(uav, (500.0, 500.0), zones)
        plan = np.vstack([rng.uniform(-3, 3, H), rng.uniform(-0.6, 0.6, H)])
        states = [uav]
        for j in range(H):
            states.append(uav_step(states[-1], Control(plan[0, j], plan[1, j]), DT, LIM))
        wp = waypoints(uav, plan)
        ref = 0.0
        skip = False
        for zone in zones:
            for i in range(2, H + 2):
                c = centre_at(zone, i * DT)
                d = float(np.hypot(*(wp[i] - c))) - zone.r_danger
                s = states[min(i, H)]
                vel_rel = s.speed * np.array([math.cos(s.course), math.sin(s.course)]) \
                    - zone.velocity
                if d <= 0.0:
                    ref += prm.c2 - d / prm.scale
                elif d < prm.scale:
                    # avoid rays within rounding of tangency
                    q = wp[i] - c
                    miss = abs(float(q[0] * vel_rel[1] - q[1] * vel_rel[0])) / np.hypot(*vel_rel)
                    if abs(miss - zone.r_danger) < 1e-6:
                        skip = True
                    if _closest_approach_hits(wp[i], vel_rel, c, zone.r_danger):
                        ref += prm.c1 * (1.0 - (d / prm.scale) ** 6)
        if skip:
            continue
        got = (pb.tracking_value(np.concatenate(plan))
               - pol.objective(pb, np.concatenate(plan))[0]) / prm.alpha
        assert got == pytest.approx(ref, abs=1e-8)
        nonzero += ref > 0
    assert nonzero > 15


def test_avoid_only_escapes_a_threat_without_a_target_and_is_none_when_clear():
    """With the target lost the service keeps the collision-cone escape: a zone dead
    ahead gets the hierarchical escape; with the cone clear there is nothing to do."""
    from companion.guidance import GuidanceConfig, GuidanceCore
    from companion.types import UAVState, Zone

    core = GuidanceCore(GuidanceConfig())
    uav = UAVState(0.0, 0.0, 20.0, 0.0)  # flying north
    ahead = Zone(7, 300.0, 0.0, 60.0, 120.0)
    d = core.avoid_only(0.0, uav, [ahead])
    assert d is not None and d.mode == "AVOID" and d.threats == (7,)
    assert abs(d.control.bank) == pytest.approx(core.config.limits.bank_max)
    beside = Zone(8, 0.0, 400.0, 60.0, 120.0)  # east of the UAV: not in the cone
    assert core.avoid_only(0.0, uav, [beside]) is None
    assert core.avoid_only(0.0, uav, []) is None


# ------------------------------------------------------- registry and settings
def test_registry_names_every_policy_once_in_the_docs_order():
    assert list(POLICIES) == ["none", "penalty", "hierarchical", "constrained"]
    for name, cls in POLICIES.items():
        assert cls.name == name and cls.summary
    assert POLICIES["penalty"].Params is PenaltyParams
    assert POLICIES["constrained"].Params is ConstrainedParams


def test_make_policy_passes_the_policys_own_params():
    from companion.guidance import make_policy

    prm = PenaltyParams(alpha=2.0, c1=1.0, c2=3.0, scale=120.0)
    cfg = GuidanceConfig(policy="penalty").with_params(prm)
    pol = make_policy(cfg)
    assert isinstance(pol, PenaltyPolicy) and pol.params == prm
    assert cfg.params["constrained"] == ConstrainedParams()  # the others untouched
    assert make_policy(replace(cfg, policy="constrained", starts=3)).starts == 3


def test_guidance_config_rejects_params_of_another_policy():
    from companion.errors import ConfigError

    with pytest.raises(ConfigError, match="penalty"):
        GuidanceConfig(params={"penalty": ConstrainedParams()})
    with pytest.raises(ConfigError) as err:
        GuidanceConfig(horizon=0)
    assert err.value.key == "horizon"


def test_a_new_policy_brings_its_settings_section():
    """A registered policy with ``Params`` gets its ``guidance.<name>`` section."""
    from pydantic import Field, ValidationError

    from companion.guidance.policies import registry
    from companion.guidance.settings import guidance_section
    from companion.types import section

    @section
    class WiggleParams:
        """Tuning of the wiggle."""

        amplitude: float = Field(default=0.1, gt=0, description="rad of wiggle.")

    class WigglePolicy(TrackingPolicy):
        name = "wiggle"
        summary = "tracking with a wiggle"
        Params = WiggleParams

    sect = guidance_section(registry(TrackingPolicy, WigglePolicy), __name__)
    cfg = sect(policy="wiggle", wiggle={"amplitude": 0.2})  # type: ignore[call-arg]
    assert cfg.wiggle == WiggleParams(0.2)  # type: ignore[attr-defined]
    with pytest.raises(ValidationError):
        sect(policy="penalty")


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


def test_modes_are_plain_strings_in_json():
    import json

    assert json.dumps({"mode": Mode.AVOID}) == '{"mode": "AVOID"}'
    assert f"{Mode.COAST}: radar stale" == "COAST: radar stale"
    assert Mode.TRACK == "TRACK" and Mode("IDLE") is Mode.IDLE
