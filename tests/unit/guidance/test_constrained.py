"""The constrained policy: every waypoint outside the grown zone (circles, ellipses,
moving and fast-approaching zones), the escape when infeasible, the constraint Jacobian."""

from __future__ import annotations

import math

import numpy as np
import pytest
from policy_problems import (
    AVOID,
    DT,
    NORTH,
    TRACK,
    H,
    assert_within_limits,
    centre_at,
    make_problem,
    waypoints,
)

from companion.guidance.policies import (
    ConstrainedParams,
    ConstrainedPolicy,
    TrackingPolicy,
    escape_control,
    look_ahead,
)
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Control, UAVState, Zone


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
