"""The planner's model, wind and radar height reach the decision problem: the setting
``guidance.model`` (default exact), the wind and altitude the decision step hands the
core, and the slant geometry of the last fused radar measurement."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance import GuidanceConfig, GuidanceCore
from companion.guidance.policies import POLICIES, ConstrainedParams, ConstrainedPolicy
from companion.guidance.policies.escape import clearances, escape_control, plan_grid
from companion.guidance.policies.hierarchical import _clear_after
from companion.guidance.policies.penalty import PenaltyPolicy
from companion.guidance.problem import DecisionProblem, build_problem
from companion.guidance.settings import GuidanceFields
from companion.maths.airspeed import airspeed_setpoint
from companion.maths.models import kinematics
from companion.maths.trajectory import arc_points, rollout
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import RadarMeasurement, TargetEstimate, UAVState, Zone
from sim_autopilot.vehicle.kinematic import KinematicDynamics

UAV = UAVState(0.0, 0.0, 20.0, 0.4)
WIND = (3.0, -4.0)


def test_the_default_planner_model_is_exact_and_paper_is_selectable() -> None:
    assert GuidanceFields().model == "exact"
    assert GuidanceConfig().guidance.model == "exact"
    assert GuidanceConfig().with_guidance(model="paper").guidance.model == "paper"
    assert GuidanceFields(model="paper").model == "paper"
    with pytest.raises(ValueError):
        GuidanceFields(model="euler")  # type: ignore[arg-type]


@pytest.mark.parametrize(("model", "slant"), [("exact", True), ("paper", False),
                                              ("exact", False)])
def test_the_core_plans_with_its_model_wind_and_radar_height(model, slant) -> None:
    core = GuidanceCore(GuidanceConfig().with_guidance(policy="none", model=model))
    rng = 400.0 if not slant else math.hypot(400.0, 120.0)
    assert core.on_radar(RadarMeasurement(0.0, rng, 0.4, slant=slant, height=120.0), UAV)
    core.on_vehicle(120.0, WIND)
    d = core.decide(0.0, UAV, [])
    est = core.estimate(0.0)
    assert est is not None
    cfg, g = core.config, core.config.guidance
    expect = build_problem(0.0, UAV, est, [], dt=g.decision_period_s, horizon=g.horizon,
                           limits=cfg.limits, radar=cfg.radar, model=model, wind=WIND,
                           height=120.0 if slant else 0.0)
    plan = np.concatenate(d.plan)
    assert d.info_gain == pytest.approx(expect.tracking_value(plan), rel=1e-12)
    other = build_problem(0.0, UAV, est, [], dt=g.decision_period_s, horizon=g.horizon,
                          limits=cfg.limits, radar=cfg.radar, model=model, wind=WIND,
                          height=0.0 if slant else 120.0)
    assert d.info_gain != pytest.approx(other.tracking_value(plan), rel=1e-6)


def test_a_slant_height_is_floored_at_zero() -> None:
    target = TargetEstimate(0.0, np.array([300.0, 0.0, 0.0, 0.0]), np.eye(4))
    for h in (-5.0, math.nan, math.inf):
        pb = build_problem(0.0, UAV, target, [], dt=1.0, horizon=3, limits=LIM,
                           radar=RadarModel(), height=h)
        assert pb.height == 0.0


ZONE = Zone(1, 114.7, 78.5, 50.0, 100.0)
NEAR = UAVState(0.0, 0.0, 24.0, -0.68)
TARGET = TargetEstimate(0.0, np.array([322.7, 107.0, 0.0, 0.0]), np.eye(4) * 25.0)


def _flown_min_clearance(uav: UAVState, plan: np.ndarray, wind: tuple[float, float]) -> float:
    """The simulator's vehicle flying the plan (bank at once, airspeed setpoint at |a|),
    minimum distance to the zone's grown boundary (115 m) over the whole flight."""
    h = plan.shape[1]
    veh = KinematicDynamics(uav, LIM)
    if wind != (0.0, 0.0):
        air_v = (uav.speed * math.cos(uav.course) - wind[0],
                 uav.speed * math.sin(uav.course) - wind[1])
        veh = KinematicDynamics(UAVState(uav.north, uav.east, math.hypot(*air_v),
                                       math.atan2(air_v[1], air_v[0])), LIM)
        veh.set_wind(*wind)
    best = math.inf
    for j in range(h + 1):
        a, phi = (plan[0, j], plan[1, j]) if j < h else (0.0, 0.0)
        veh.command_bank(phi)
        veh.command_speed(airspeed_setpoint(veh.state, a, LIM, 1.0, wind), abs(a))
        for _ in range(50):
            veh.step(0.02)
            best = min(best, math.hypot(veh.north - ZONE.north, veh.east - ZONE.east) - 115.0)
    return best


@pytest.mark.parametrize("wind", [(0.0, 0.0), WIND])
def test_exact_waypoints_alone_keep_the_flown_path_near_the_margin(wind) -> None:
    """With (1) as printed, waypoint constraints alone let the flown path cut 5+ m into
    the margin (tests/unit/guidance/test_subpoints.py); with the exact model the
    waypoints are where the vehicle flies, so only the chord between them is unguarded."""
    pb = build_problem(0.0, NEAR, TARGET, [ZONE], dt=1.0, horizon=5, limits=LIM,
                       radar=RadarModel(), margin=15.0, model="exact", wind=wind)
    d = ConstrainedPolicy(ConstrainedParams(subpoints=0)).decide(pb)
    assert _flown_min_clearance(NEAR, d.plan, wind) > -1.0
    arcs = ConstrainedPolicy(ConstrainedParams(subpoints=4)).decide(pb)
    assert _flown_min_clearance(NEAR, arcs.plan, wind) > -0.05


@pytest.mark.parametrize("name", list(POLICIES))
def test_every_policy_decides_in_the_exact_model_and_a_wind(name) -> None:
    pb = build_problem(0.0, NEAR, TARGET, [ZONE], dt=1.0, horizon=5, limits=LIM,
                       radar=RadarModel(), margin=15.0, model="exact", wind=WIND, height=120.0)
    d = POLICIES[name]().decide(pb)
    assert math.isfinite(d.control.accel) and math.isfinite(d.control.bank)
    assert abs(d.control.bank) <= LIM.bank_max


def _exact_problem(wind: tuple[float, float]) -> DecisionProblem:
    return build_problem(0.0, NEAR, TARGET, [ZONE], dt=1.0, horizon=5, limits=LIM,
                         radar=RadarModel(), margin=15.0, model="exact", wind=wind)


def test_the_escapes_look_ahead_in_the_problems_model_and_wind() -> None:
    """The two-step escape's separation and the look-ahead's clearances are those of the
    exact model's rollout in the wind, not of (1) in calm air."""
    pb = _exact_problem(WIND)
    zt = pb.zones[0]
    z, sep = escape_control(pb, zt)
    p2 = rollout(NEAR, z, 1.0, LIM, False, "exact", WIND).positions[2]
    assert sep == pytest.approx(float(zt.shape.separation((p2 - zt.centres[2])[None])[0]))
    plans = plan_grid(pb)[::25]
    got = clearances(pb, plans, 2)
    for k, plan in enumerate(plans):
        ro = rollout(NEAR, plan, 1.0, LIM, False, "exact", WIND)
        pts = np.concatenate([ro.positions[2:], arc_points(ro, plan, 1.0, 2, False).points
                              .reshape(-1, 2)])
        dist = np.hypot(*(pts - zt.centres[0]).T) - 115.0  # a static circle
        np.testing.assert_allclose(got[k], dist, atol=1e-9)


def test_the_hold_filter_sees_the_ground_velocity_in_the_wind() -> None:
    """The hierarchical hold keeps a tracking bank only if the velocity one step on is out
    of every cone: the ground velocity of the exact model in the wind."""
    uav = UAVState(0.0, 0.0, 20.0, 0.0)  # north, the zone's cone 6 degrees to the right
    zone = Zone(1, 300.0, 150.0, 50.0, 100.0)
    pb, windy = (build_problem(0.0, uav, TARGET, [zone], dt=1.0, horizon=5, limits=LIM,
                               radar=RadarModel(), margin=15.0, model="exact", wind=w)
                 for w in ((0.0, 0.0), (0.0, 12.0)))
    verdicts = []
    for phi in np.linspace(-LIM.bank_max, LIM.bank_max, 15):
        for prob in (pb, windy):
            air = prob.air
            n, e, v, th = kinematics(air.north, air.east, air.speed, air.course, 0.0, phi, 1.0,
                                     LIM, "exact", prob.wind)
            vel = float(v) * np.array([math.cos(th), math.sin(th)]) + np.asarray(prob.wind)
            rel = np.array([float(n), float(e)]) - prob.zones[0].centres[1]
            expect = prob.zones[0].shape.time_to_collision(rel, vel) is None
            assert _clear_after(prob, 0.0, float(phi)) == expect
            verdicts.append(expect)
    assert len(set(verdicts)) == 2


def test_the_penalty_gates_on_the_ground_velocity_in_the_wind() -> None:
    """Tracking north over the ground in a 12 m/s wind blowing east (so heading west of
    north), the track, not the heading, closes on a zone ahead and to the right: the cone
    gate of (16) must see the drift."""
    uav = UAVState(0.0, 0.0, 20.0, 0.0)
    zone = Zone(1, 150.0, 60.0, 20.0, 50.0)
    target = TargetEstimate(0.0, np.array([400.0, 0.0, 0.0, 0.0]), np.eye(4))
    pb = build_problem(0.0, uav, target, [zone], dt=1.0, horizon=5, limits=LIM,
                       radar=RadarModel(), margin=15.0, model="exact", wind=(0.0, 12.0))
    path = pb.path(np.zeros(10))
    pol = PenaltyPolicy()
    assert pol.penalty(pb, path)[0] > 1.0
    heading_only = dataclasses.replace(path, wind=(0.0, 0.0))  # same waypoints, air velocity
    assert pol.penalty(pb, heading_only)[0] == 0.0
