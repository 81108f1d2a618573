"""Every avoidance policy with a polygon and an inclusion fence, in closed loop on
model (1): the target drives north towards the fence's edge and past an exclusion
polygon on its road; the policies keep out of the polygon and inside the fence (the
blind tracker leaves the fence: the case is a real one)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance.policies import POLICIES
from companion.guidance.problem import build_problem
from companion.maths.models import kinematics
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import TargetEstimate, UAVState, Zone
from companion.zones import danger_shape, polygon_zone

FENCE = polygon_zone(1, [(-300.0, -400.0), (600.0, -400.0), (600.0, 400.0),
                         (-300.0, 400.0)], 50.0, inclusion=True)
BLOCK = polygon_zone(2, [(150.0, -60.0), (150.0, 60.0), (260.0, 80.0), (260.0, -50.0)], 40.0)


def fly(policy_name: str, steps: int = 60) -> tuple[float, float]:
    """The least danger clearance (m) to the polygon and to the fence over the flight
    (the danger boundary: the polygon grown by 40 m, the fence shrunk by 50 m)."""
    policy = POLICIES[policy_name]()
    uav = UAVState(-200.0, 0.0, 20.0, 0.0)
    zones: list[Zone] = [FENCE, BLOCK]
    worst = {1: math.inf, 2: math.inf}
    warm = None
    for k in range(steps):
        t = float(k)
        target = min(-150.0 + 15.0 * t, 700.0)  # north along east = 0, stops past the fence
        est = TargetEstimate(t, np.array([target, 0.0, 15.0, 0.0]), np.eye(4))
        pb = build_problem(t, uav, est, zones, dt=1.0, horizon=5, limits=LIM,
                           radar=RadarModel(), margin=15.0)
        d = policy.decide(pb, warm)
        warm = np.concatenate([d.plan[0][1:], [0.0], d.plan[1][1:], [0.0]])
        for _ in range(10):
            n, e, v, c = kinematics(uav.north, uav.east, uav.speed, uav.course,
                                    d.control.accel, d.control.bank, 0.1, LIM)
            uav = UAVState(float(n), float(e), float(v), float(c))
            for z in zones:
                rel = uav.position - z.centre_at(t)
                worst[z.zone_id] = min(worst[z.zone_id], danger_shape(z).signed_distance(rel))
    return worst[2], worst[1]


def test_the_blind_tracker_enters_the_polygon_and_leaves_the_fence() -> None:
    poly, fence = fly("none")
    assert poly < -40.0 and fence < -50.0  # past the no-fly boundaries


@pytest.mark.parametrize("name", ["penalty", "hierarchical", "constrained"])
def test_avoidance_keeps_out_of_the_polygon_and_inside_the_fence(name: str) -> None:
    poly, fence = fly(name)
    assert poly > 0.0, poly
    assert fence > 0.0, fence
