"""The penalty policy (15)-(16): the penalty's value and growth, its weights, zero outside
the cone, the gradient, and an independent reference on random circle problems
(distances with plain hypot)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from policy_problems import (
    AVOID,
    DT,
    NORTH,
    TEST_PENALTY,
    TRACK,
    ZONE_ABEAM,
    ZONE_AHEAD,
    H,
    assert_within_limits,
    centre_at,
    make_problem,
    waypoints,
)

from companion.guidance.policies import PenaltyParams, PenaltyPolicy
from companion.guidance.problem import DecisionProblem
from companion.maths.models import uav_step
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Control, UAVState, Zone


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
