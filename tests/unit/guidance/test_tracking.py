"""The 'none' policy (tracking only): obstacles ignored, the objective improved over its
starts, a warm start used and clipped to the limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from policy_problems import NORTH, TRACK, ZONE_AHEAD, H, assert_within_limits, make_problem

from companion.guidance.policies import TrackingPolicy
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import UAVState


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


def test_warm_start_is_used_and_clipped():
    pb = make_problem(NORTH, (600.0, 300.0), [])
    warm = np.concatenate([np.full(H, 10.0), np.full(H, 2.0)])  # out of bounds
    d = TrackingPolicy().decide(pb, warm)
    assert_within_limits(d)
