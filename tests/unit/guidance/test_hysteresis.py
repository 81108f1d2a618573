"""The hierarchical policy's hysteresis (``guidance.hierarchical.hysteresis_s``): with 0
it switches as the paper does; otherwise tracking resumes only once the cone has been
clear that long, and a closed loop past a zone switches a fraction as often."""

from __future__ import annotations

import itertools
import math

import numpy as np

from companion.estimation import RadarModel
from companion.guidance.policies import HierarchicalParams, HierarchicalPolicy, TrackingPolicy
from companion.guidance.problem import DecisionProblem, build_problem
from companion.maths.models import kinematics
from companion.testing.numeric import fly_period
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Mode, TargetEstimate, UAVState, Zone
from companion.zones import in_collision_cone

H = 5
DT = 1.0
NORTH = UAVState(0.0, 0.0, 20.0, 0.0)
AHEAD = Zone(1, 300.0, 0.0, 80.0, 150.0)


def make_problem(t: float, uav: UAVState, zones: list[Zone],
                 tgt: tuple[float, float] = (600.0, 0.0),
                 tgt_vel: tuple[float, float] = (0.0, 0.0)) -> DecisionProblem:
    est = TargetEstimate(t, np.array([*tgt, *tgt_vel], float), np.eye(4))
    return build_problem(t, uav, est, zones, dt=DT, horizon=H, limits=LIM, radar=RadarModel(),
                         margin=15.0)


def test_defaults_keep_the_paper_escape_and_a_hysteresis() -> None:
    prm = HierarchicalParams()
    assert prm.escape == "two-step" and prm.hysteresis_s == 4.0


def test_zero_hysteresis_is_the_paper_switching() -> None:
    pol = HierarchicalPolicy(HierarchicalParams(hysteresis_s=0.0))
    assert pol.decide(make_problem(0.0, NORTH, [AHEAD])).mode == Mode.AVOID
    clear = make_problem(1.0, NORTH, [])
    d = pol.decide(clear)
    assert d.mode == Mode.TRACK and d.control == TrackingPolicy().decide(clear).control


def test_tracking_resumes_once_the_cone_has_been_clear_that_long() -> None:
    pol = HierarchicalPolicy(HierarchicalParams(hysteresis_s=3.0))
    assert pol.decide(make_problem(0.0, NORTH, [AHEAD])).mode == Mode.AVOID
    modes = [pol.decide(make_problem(t, NORTH, [])).mode for t in (1.0, 2.0, 3.0, 4.0, 5.0)]
    assert modes == [Mode.AVOID, Mode.AVOID, Mode.AVOID, Mode.TRACK, Mode.TRACK]  # clear from 1
    # a threat again restarts it; reset() forgets it
    assert pol.decide(make_problem(6.0, NORTH, [AHEAD])).mode == Mode.AVOID
    assert pol.decide(make_problem(7.0, NORTH, [])).mode == Mode.AVOID
    pol.reset()
    assert pol.decide(make_problem(8.0, NORTH, [])).mode == Mode.TRACK


def _velocity_after(uav: UAVState, accel: float, bank: float) -> tuple[np.ndarray, np.ndarray]:
    n, e, v, th = kinematics(uav.north, uav.east, uav.speed, uav.course, accel, bank, DT, LIM)
    return np.array([float(n), float(e)]), float(v) * np.array([math.cos(th), math.sin(th)])


def test_the_hold_keeps_the_velocity_out_of_the_cone_and_restarts_the_clock() -> None:
    # North-bound, the zone to the north-east is out of the cone; the target beyond it
    # pulls the tracker into the cone.
    zone = Zone(2, 250.0, 175.0, 60.0, 100.0)
    pb = make_problem(1.0, NORTH, [zone], tgt=(600.0, 360.0))
    assert pb.threats() == []
    track = TrackingPolicy().decide(pb)
    pos, vel = _velocity_after(NORTH, track.control.accel, track.control.bank)
    centre = zone.centre_at(2.0)
    assert in_collision_cone(centre - pos, vel, zone, 115.0)  # tracking would turn into it
    pol = HierarchicalPolicy(HierarchicalParams(hysteresis_s=2.0))
    assert pol.decide(make_problem(0.0, NORTH, [AHEAD])).mode == Mode.AVOID
    d = pol.decide(pb)
    assert d.mode == Mode.AVOID and d.threats == ()
    pos, vel = _velocity_after(NORTH, d.control.accel, d.control.bank)
    assert not in_collision_cone(centre - pos, vel, zone, 115.0)
    assert d.control.bank > 0.0  # still turns towards the target, as far as is clear
    # the rejected tracking control restarted the clear time at t = 1
    modes = [pol.decide(make_problem(t, NORTH, [])).mode for t in (2.0, 3.0)]
    assert modes == [Mode.AVOID, Mode.TRACK]


def _fly(s: UAVState, accel: float, bank: float) -> UAVState:
    """The continuous kinematics over one period (midpoint rule)."""
    return fly_period(s, accel, bank, LIM, DT)[0]


def closed_loop(hysteresis: float, steps: int = 80) -> tuple[int, float]:
    """Shadow a target driving east through a zone on its road: (mode switches, least
    clearance to the danger boundary at the waypoints)."""
    pol = HierarchicalPolicy(HierarchicalParams(hysteresis_s=hysteresis))
    zone = Zone(1, 0.0, 700.0, 80.0, 150.0)
    uav = UAVState(-150.0, -50.0, 20.0, math.pi / 2)
    warm = None
    modes = []
    worst = math.inf
    for k in range(steps):
        t = k * DT
        d = pol.decide(make_problem(t, uav, [zone], tgt=(0.0, 15.0 * t), tgt_vel=(0.0, 15.0)),
                       warm)
        warm = np.concatenate([np.append(d.plan[0, 1:], 0.0), np.append(d.plan[1, 1:], 0.0)])
        modes.append(d.mode)
        uav = _fly(uav, d.control.accel, d.control.bank)
        worst = min(worst, math.hypot(uav.north, uav.east - 700.0) - 150.0)
    return sum(a != b for a, b in itertools.pairwise(modes)), worst


def test_hysteresis_suppresses_the_chatter_past_a_zone() -> None:
    paper, paper_clearance = closed_loop(0.0)
    default, clearance = closed_loop(HierarchicalParams().hysteresis_s)
    assert paper >= 20  # the paper's switching chatters here
    assert default <= paper / 5
    assert clearance > 0.0 and paper_clearance > 0.0
