"""The hierarchical policy (17)-(19): the collision-cone escape while the velocity is in a
cone, tracking once clear; moving zones, the most imminent threat, ellipses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from policy_problems import (
    AVOID,
    DT,
    NORTH,
    TRACK,
    ZONE_ABEAM,
    ZONE_AHEAD,
    H,
    assert_within_limits,
    centre_at,
    make_problem,
)

from companion.guidance.policies import HierarchicalPolicy, TrackingPolicy, escape_control
from companion.maths.models import uav_step
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Control, UAVState, Zone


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
