"""One safety margin (``guidance.margin_m``) for every avoidance policy: the penalty's
boundary, the hierarchical cone test and escape, and the constrained policy's
constraints are all the danger boundary grown by it. Distances are recomputed with
plain hypot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance import GuidanceConfig, GuidanceCore, GuidanceFields, make_policy
from companion.guidance.policies import (
    POLICIES,
    ConstrainedParams,
    ConstrainedPolicy,
    HierarchicalPolicy,
    PenaltyParams,
    PenaltyPolicy,
    TrackingPolicy,
)
from companion.guidance.problem import DecisionProblem, build_problem
from companion.maths.models import uav_step
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import (
    Control,
    Mode,
    RadarMeasurement,
    TargetEstimate,
    UAVState,
    Zone,
)
from companion.zones import Ellipse

H = 5
DT = 1.0
NORTH = UAVState(0.0, 0.0, 20.0, 0.0)
# North-bound, the UAV's line passes 108 m from the centre: outside the cone of the
# 100 m danger boundary, inside the cone of the boundary grown by 15 m.
GRAZED = Zone(1, 300.0, 108.0, 50.0, 100.0)


def make_problem(uav: UAVState, zones: list[Zone], margin: float,
                 tgt: tuple[float, float] = (600.0, 0.0)) -> DecisionProblem:
    est = TargetEstimate(0.0, np.array([*tgt, 0.0, 0.0]), np.eye(4) * 25.0)
    return build_problem(0.0, uav, est, zones, dt=DT, horizon=H, limits=LIM,
                         radar=RadarModel(), margin=margin)


def waypoints(uav: UAVState, plan: np.ndarray) -> np.ndarray:
    states = [uav]
    for j in range(H):
        states.append(uav_step(states[-1], Control(plan[0, j], plan[1, j]), DT, LIM))
    states.append(uav_step(states[-1], Control(0.0, 0.0), DT, LIM))
    return np.array([[s.north, s.east] for s in states])


def test_one_margin_shared_by_every_policy_with_the_constrained_default() -> None:
    assert GuidanceFields().margin_m == 15.0 == GuidanceConfig().guidance.margin_m
    assert "margin_m" not in ConstrainedParams.__dataclass_fields__
    for cls in POLICIES.values():
        if cls.Params is not None:
            assert not any("margin" in f for f in cls.Params.__dataclass_fields__)


def test_the_problem_grows_every_danger_boundary_by_the_margin() -> None:
    ellipse = Zone(2, 0.0, 400.0, 40.0, 120.0, minor_ratio=0.5, orientation=0.3)
    pb = make_problem(NORTH, [GRAZED, ellipse], margin=15.0)
    assert pb.margin == 15.0
    shapes = [zt.shape for zt in pb.zones]
    assert all(isinstance(sh, Ellipse) for sh in shapes)
    assert [sh.a for sh in shapes] == [115.0, 135.0]  # type: ignore[attr-defined]
    assert shapes[1].b == pytest.approx(75.0)  # type: ignore[attr-defined]  # 60 + 15
    bare = make_problem(NORTH, [GRAZED], margin=0.0).zones[0].shape
    assert bare.signed_distance(np.array([0.0, 100.0])) == pytest.approx(0.0)
    assert shapes[0].signed_distance(np.array([0.0, 115.0])) == pytest.approx(0.0)


def test_hierarchical_cone_test_and_escape_use_the_grown_zone() -> None:
    bare = make_problem(NORTH, [GRAZED], margin=0.0)
    grown = make_problem(NORTH, [GRAZED], margin=15.0)
    assert bare.threats() == [] and [zt.zone.zone_id for _, zt in grown.threats()] == [1]
    assert HierarchicalPolicy().decide(bare).mode == Mode.TRACK
    d = HierarchicalPolicy().decide(grown)
    assert d.mode == Mode.AVOID and d.threats == (1,)
    assert d.control.bank < 0.0  # away from the zone (east of the line): turn left


def _straight_penalty(start_north: float, east: float, radius: float,
                      prm: PenaltyParams) -> float:
    """f_obstacle of (16) summed over waypoints 2..H+1 of level flight north at 20 m/s,
    for a zone at (0, east), every waypoint in the cone of ``radius``."""
    total = 0.0
    for i in range(2, H + 2):
        gap = math.hypot(start_north + 20.0 * i, east) - radius
        if gap <= 0.0:
            total += prm.c2 - gap / prm.scale
        elif gap < prm.scale:
            total += prm.c1 * (1.0 - (gap / prm.scale) ** 6)
    return total


@pytest.mark.parametrize("margin", [0.0, 15.0])
def test_penalty_is_evaluated_against_the_grown_boundary(margin: float) -> None:
    prm = PenaltyParams(alpha=4.0, c1=1.0, c2=4.0, scale=150.0)
    pol = PenaltyPolicy(prm)
    zone = Zone(1, 0.0, 5.0, 50.0, 100.0)
    uav = UAVState(-215.0, 0.0, 20.0, 0.0)  # waypoints 175 .. 95 m from the centre
    pb = make_problem(uav, [zone], margin, tgt=(0.0, 600.0))
    z0 = np.zeros(2 * H)
    pen = (pb.tracking_value(z0) - pol.objective(pb, z0)[0]) / prm.alpha
    assert pen == pytest.approx(_straight_penalty(-215.0, 5.0, 100.0 + margin, prm), abs=1e-9)


def test_penalty_policy_keeps_its_waypoints_out_of_the_grown_zone() -> None:
    zone = Zone(1, 250.0, 0.0, 50.0, 100.0)
    d = PenaltyPolicy().decide(make_problem(NORTH, [zone], margin=15.0))
    wp = waypoints(NORTH, d.plan)
    assert np.all(np.hypot(*(wp[2:] - [250.0, 0.0]).T) >= 115.0 - 0.5)


def test_constrained_keeps_the_margin_it_is_given() -> None:
    zone = Zone(1, 250.0, 0.0, 50.0, 100.0)
    for margin in (0.0, 15.0, 30.0):
        pb = make_problem(NORTH, [zone], margin)
        d = ConstrainedPolicy().decide(pb)
        dist = np.hypot(*(waypoints(NORTH, d.plan)[2:] - [250.0, 0.0]).T)
        assert dist.min() >= 100.0 + margin - 0.05
        assert dist.min() <= 100.0 + margin + 3.0  # and plans against that boundary


def test_tracking_only_policy_is_blind_to_the_margin() -> None:
    bare = make_problem(NORTH, [GRAZED], margin=0.0)
    grown = make_problem(NORTH, [GRAZED], margin=15.0)
    assert TrackingPolicy().decide(bare).control == TrackingPolicy().decide(grown).control


@pytest.mark.parametrize("margin", [0.0, 15.0])
def test_the_core_builds_its_problems_with_the_configured_margin(margin: float) -> None:
    cfg = GuidanceConfig().with_guidance(policy="hierarchical", margin_m=margin)
    core = GuidanceCore(cfg)
    core.on_radar(RadarMeasurement(0.0, 600.0, 0.0), NORTH)
    d = core.decide(0.0, NORTH, [GRAZED])
    assert d.mode == (Mode.AVOID if margin else Mode.TRACK)
    lost = core.avoid_only(0.0, NORTH, [GRAZED])  # the lost-target escape too
    assert (lost is not None) == bool(margin)
    assert make_policy(cfg).escape_name == "two-step"
