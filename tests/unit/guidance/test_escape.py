"""The escapes (``companion.guidance.policies.escape``): the paper's two-step (19) and our
look-ahead (max-min clearance over the horizon). Closed loops fly the continuous
kinematics (midpoint rule) and measure clearances along the flown path."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pytest

from companion.estimation import RadarModel
from companion.guidance.policies import (
    ESCAPES,
    ConstrainedPolicy,
    HierarchicalParams,
    HierarchicalPolicy,
    escape_control,
    look_ahead,
    two_step,
)
from companion.guidance.policies.escape import Escape, plan_grid
from companion.guidance.problem import AvoidanceProblem, build_avoidance, build_problem
from companion.testing.numeric import fly_period
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import TargetEstimate, UAVState, Zone

H = 5
DT = 1.0
EAST = UAVState(0.0, 0.0, 20.0, math.pi / 2)


def fly(s: UAVState, accel: float, bank: float
        ) -> tuple[UAVState, list[tuple[float, float, float]]]:
    """One period of the continuous kinematics: the end state and (dt, north, east)."""
    return fly_period(s, accel, bank, LIM, DT, n=50)


def avoidance_loop(uav: UAVState, zone: Zone, escape: Escape, steps: int = 12,
                   margin: float = 0.0) -> tuple[float, float, int]:
    """Escape while a cone holds, else level flight (the lost-target avoidance):
    (least danger clearance, least no-fly clearance, waypoints in the danger zone)."""
    worst_d = worst_nf = math.inf
    inside = 0
    for k in range(steps):
        t = k * DT
        c = zone.centre_at(t)
        now = Zone(zone.zone_id, float(c[0]), float(c[1]), zone.r_nofly, zone.r_danger,
                   zone.vel_north, zone.vel_east, zone.minor_ratio, zone.orientation, t)
        pb = build_avoidance(t, uav, [now], dt=DT, horizon=H, limits=LIM, margin=margin)
        threats = [zt for _, zt in pb.threats()]
        z = escape(pb, threats)[0] if threats else np.zeros(2 * H)
        uav, path = fly(uav, z[0], z[H])
        for dt, n, e in path:
            cen = zone.centre_at(t + dt)
            d = math.hypot(n - cen[0], e - cen[1])
            worst_d = min(worst_d, d - zone.r_danger)
            worst_nf = min(worst_nf, d - zone.r_nofly)
        cen = zone.centre_at(t + DT)
        inside += math.hypot(uav.north - cen[0], uav.east - cen[1]) <= zone.r_danger
    return worst_d, worst_nf, inside


def test_both_escapes_are_registered_and_selectable() -> None:
    assert set(ESCAPES) == {"two-step", "look-ahead"}
    assert ESCAPES["two-step"] is two_step and ESCAPES["look-ahead"] is look_ahead
    assert HierarchicalPolicy().escape_name == "two-step"  # the paper's, for reproduction
    assert ConstrainedPolicy().escape_name == "look-ahead"
    pb = build_problem(0.0, EAST, TargetEstimate(0.0, np.array([0.0, 900.0, 0.0, 0.0]),
                                                 np.eye(4)),
                       [Zone(1, 0.0, 400.0, 80.0, 150.0)], dt=DT, horizon=H, limits=LIM,
                       radar=RadarModel())
    threats = [zt for _, zt in pb.threats()]
    for name in ("two-step", "look-ahead"):
        d = HierarchicalPolicy(HierarchicalParams(escape=name)).decide(pb)
        z, value = ESCAPES[name](pb, threats)
        assert (d.control.accel, d.control.bank) == (z[0], z[H])
        assert d.objective == pytest.approx(value)
    np.testing.assert_array_equal(two_step(pb, threats)[0], escape_control(pb, threats[0])[0])


def test_the_grid_holds_constant_and_turn_then_level_plans() -> None:
    pb = build_avoidance(0.0, EAST, [], dt=DT, horizon=H, limits=LIM)
    plans = plan_grid(pb)
    assert plans.shape[1] == 2 * H
    assert np.all(np.abs(plans[:, :H]) <= LIM.accel_max + 1e-12)
    assert np.all(np.abs(plans[:, H:]) <= LIM.bank_max + 1e-12)
    full = plans[(plans[:, H:] == LIM.bank_max).all(axis=1)]
    assert len(full) == 5  # every acceleration, full right bank throughout
    one = plans[(plans[:, H] == -LIM.bank_max) & (plans[:, H + 1:] == 0.0).all(axis=1)]
    assert len(one) == 5  # full left bank for one step, then level


def horizon_clearance(pb: AvoidanceProblem, zone: Zone, z: np.ndarray) -> float:
    """Least clearance to the danger boundary along the flown plan over H + 1 steps."""
    uav, worst = pb.uav, math.inf
    for j in range(H + 1):
        a, phi = (z[j], z[H + j]) if j < H else (0.0, 0.0)
        uav, path = fly(uav, a, phi)
        for dt, n, e in path:
            c = zone.centre_at(pb.time + j * DT + dt)
            worst = min(worst, math.hypot(n - c[0], e - c[1]) - zone.r_danger)
    return worst


def test_look_ahead_value_is_the_clearance_of_its_plan_over_the_horizon() -> None:
    zone = Zone(1, 30.0, 500.0, 80.0, 150.0, vel_east=-70.0)
    pb = build_avoidance(0.0, EAST, [zone], dt=DT, horizon=H, limits=LIM)
    z, value = look_ahead(pb)
    assert horizon_clearance(pb, zone, z) == pytest.approx(value, abs=1.0)
    z2, _ = two_step(pb, [zt for _, zt in pb.threats()])
    # two-step looks at p_2 only: over the horizon it passes closer
    assert value >= horizon_clearance(pb, zone, z2) + 10.0


@pytest.mark.parametrize("speed", [15.0, 20.0])
def test_look_ahead_beats_two_step_against_a_fast_head_on_zone(speed: float) -> None:
    """A zone detected 500 m ahead, closing head-on at 70 m/s (the fast-obstacle case):
    the danger boundary cannot be avoided, the no-fly zone can."""
    uav = UAVState(0.0, 0.0, speed, math.pi / 2)
    zone = Zone(1, 0.0, 500.0, 80.0, 150.0, vel_east=-70.0)
    d2, _, _ = avoidance_loop(uav, zone, two_step)
    dl, nfl, _ = avoidance_loop(uav, zone, look_ahead)
    assert dl >= d2 + 10.0
    assert nfl > 15.0


def test_look_ahead_beats_two_step_from_inside_a_zone() -> None:
    """Inside a zone that overtakes the UAV (25 m/s, the UAV at 20): (19) keeps running
    ahead of its centre; the look-ahead turns out of its path."""
    zone = Zone(2, 0.0, -60.0, 50.0, 150.0, vel_east=25.0)
    _, _, inside2 = avoidance_loop(EAST, zone, two_step, margin=15.0)
    _, _, inside_l = avoidance_loop(EAST, zone, look_ahead, margin=15.0)
    assert inside2 == 12  # never out within the 12 s flown
    assert inside_l <= inside2 - 3


@pytest.mark.parametrize(("speed", "course", "centre"), [
    (20.0, math.pi / 2, (80.0, 60.0)),  # the start-inside scenario's geometry
    (20.0, 2.0, (-30.0, 90.0)),
    (14.0, 1.0, (100.0, 0.0)),
])
def test_look_ahead_leaves_a_static_zone_no_later_than_two_step(
        speed: float, course: float, centre: tuple[float, float]) -> None:
    uav = UAVState(0.0, 0.0, speed, course)
    zone = Zone(3, *centre, 50.0, 170.0)
    _, _, inside2 = avoidance_loop(uav, zone, two_step, steps=14, margin=15.0)
    _, _, inside_l = avoidance_loop(uav, zone, look_ahead, steps=14, margin=15.0)
    assert 0 < inside_l <= inside2


def test_constrained_escapes_from_inside_the_grown_zone() -> None:
    """Between the danger boundary and the margin, heading out: a feasible plan may exist,
    but the policy escapes first (the look-ahead's plan and clearance)."""
    zone = Zone(1, 0.0, 110.0, 50.0, 100.0)
    uav = UAVState(0.0, 0.0, 20.0, -math.pi / 2)  # 110 m from the centre, flying away
    est = TargetEstimate(0.0, np.array([0.0, -500.0, 0.0, 0.0]), np.eye(4))
    pb = build_problem(0.0, uav, est, [zone], dt=DT, horizon=H, limits=LIM,
                       radar=RadarModel(), margin=15.0)
    d = ConstrainedPolicy().decide(pb)
    z, value = look_ahead(pb)
    assert d.mode.value == "AVOID" and d.threats == (1,)
    assert (d.control.accel, d.control.bank) == (z[0], z[H])
    assert d.objective == pytest.approx(value)


def test_look_ahead_is_fast() -> None:
    zones = [Zone(1, 30.0, 500.0, 80.0, 150.0, vel_east=-70.0), Zone(2, 200.0, 100.0, 40.0, 90.0,
                                                                      minor_ratio=0.5)]
    pb = build_avoidance(0.0, EAST, zones, dt=DT, horizon=H, limits=LIM)
    times = []
    for _ in range(15):
        t0 = time.process_time()
        look_ahead(pb)
        times.append(time.process_time() - t0)
    assert statistics.median(times) < 0.015  # a few ms on a laptop
