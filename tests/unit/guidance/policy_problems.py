"""The decision problems the policy tests share: a problem builder at the paper's limits, the
waypoints of a plan by repeated uav_step, the limits every decision must keep, and the
zones ahead and abeam of a north-bound UAV."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance.policies import PenaltyParams
from companion.guidance.problem import DecisionProblem, build_problem
from companion.maths.models import uav_step
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Control, Mode, TargetEstimate, UAVState, Zone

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
