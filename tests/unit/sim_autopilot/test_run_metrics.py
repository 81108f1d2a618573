"""The second-round per-run metrics: continuous danger clearance, bank reversals and
position NEES (sim_autopilot.world.world), in the world and in the sim's run summary."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from companion.mavlink.transports import VirtualBus
from sim_autopilot.runs.runner import RunOptions, SimRunner
from sim_autopilot.world.scenario import Scenario, parse_scenario
from sim_autopilot.world.scoring import BANK_REVERSAL_DEG, bank_reversals, position_nees
from sim_autopilot.world.world import World

DEG = math.pi / 180.0


def straight_east(obstacles: list[dict[str, Any]], duration_s: float = 40.0) -> Scenario:
    """The UAV from (0, 0) due east at 20 m/s; a parked target far away; no randomness."""
    return parse_scenario({
        "name": "straight", "duration_s": duration_s,
        "origin": {"lat_deg": 47.4, "lon_deg": 8.5, "alt_m": 400.0},
        "uav": {"north": 0, "east": 0, "speed": 20, "heading_deg": 90,
                "limits": {"speed_min": 12, "speed_max": 30, "accel_max": 3,
                           "bank_max_deg": 35}},
        "target": {"north": 3000, "east": 0, "vel_north": 0, "vel_east": 0},
        "radar": {"sigma_r": 0.01, "sigma_phi": 0.0001, "period_s": 1.0},
        "obstacle_detection_range_m": 500,
        "obstacles": obstacles,
    }, "test")


def fly_straight(sc: Scenario, seconds: int) -> World:
    world = World(sc, 0)
    world.vehicle.command_bank(0.0)
    for _ in range(seconds):
        world.record_waypoint()
        world.advance(1.0)
    return world


# -- continuous danger clearance -------------------------------------------------------

def test_clearances_are_the_closest_approach_to_each_boundary() -> None:
    # passes 30 m abeam of the centre: 20 m from the no-fly circle, 10 m from the danger one
    world = fly_straight(straight_east([{"north": 30, "east": 500, "r_nofly": 10,
                                         "r_danger": 20}]), 40)
    m = world.metrics.per_run()
    assert m["min_nofly_clearance_m"] == pytest.approx(20.0, abs=0.01)
    assert m["min_danger_clearance_m"] == pytest.approx(10.0, abs=0.01)
    assert m["danger_waypoints"] == 0


def test_danger_clearance_sees_a_crossing_between_two_waypoints() -> None:
    # waypoints at east 500 and 520 are both 10 m from the centre: outside a 6 m danger
    # circle; the flight between them crosses it through the centre
    world = fly_straight(straight_east([{"north": 0, "east": 510, "r_nofly": 3,
                                         "r_danger": 6}]), 40)
    m = world.metrics.per_run()
    assert m["danger_waypoints"] == 0 and m["nofly_waypoints"] == 0
    assert m["min_danger_clearance_m"] == pytest.approx(-6.0, abs=0.05)
    assert m["min_nofly_clearance_m"] == pytest.approx(-3.0, abs=0.05)


def test_a_moving_zone_is_measured_where_it_is_now() -> None:
    # the zone drives north at 10 m/s from 100 m south of the track: it crosses the
    # track at t = 10 s, when the UAV is at east 200, 300 m short of it
    world = fly_straight(straight_east([{"north": -100, "east": 500, "r_nofly": 10,
                                         "r_danger": 20, "vel_north": 10}]), 30)
    # closest approach of the relative motion (-20, 10) m/s from (-100, 500) m
    rel0, v = np.array([-100.0, 500.0]), np.array([10.0, -20.0])
    t = -float(rel0 @ v) / float(v @ v)
    closest = float(np.hypot(*(rel0 + v * t)))
    assert world.metrics.min_danger_clearance == pytest.approx(closest - 20.0, abs=0.05)


def test_no_zone_means_infinite_clearance() -> None:
    world = fly_straight(straight_east([]), 3)
    assert world.metrics.min_danger_clearance == math.inf


def test_the_sim_run_summary_reports_the_danger_clearance() -> None:
    sc = straight_east([{"north": 30, "east": 100, "r_nofly": 10, "r_danger": 20}], 10)
    runner = SimRunner(sc, 0, VirtualBus((1, 1), (255, 190)).a, RunOptions())
    runner.world.advance(8.0)
    summary = runner.summary()
    assert summary["min_danger_clearance_m"] == pytest.approx(10.0, abs=0.01)
    assert summary["min_nofly_clearance_m"] == pytest.approx(20.0, abs=0.01)


# -- bank reversals -------------------------------------------------------------------

@pytest.mark.parametrize(("banks_deg", "expected"), [
    ([], 0),
    ([20.0], 0),
    ([20.0, 30.0, 5.0, 0.0, 10.0], 0),  # tightened, eased, levelled: no sign change
    ([6.0, -6.0], 1),  # a 12 deg swing through zero
    ([4.0, -4.0], 0),  # an 8 deg swing: below the threshold
    ([5.0, -5.0], 0),  # exactly 10 deg: not more than it
    ([20.0, -20.0, 20.0, -20.0], 3),  # chatter: every decision
    ([20.0, 0.0, -20.0], 0),  # through a level command: no sign change between neighbours
    ([-30.0, 1.0], 1),
], ids=["empty", "one", "same-sign", "small-reversal", "below", "at-threshold", "chatter",
        "via-level", "to-nearly-level"])
def test_bank_reversals_by_hand(banks_deg: list[float], expected: int) -> None:
    assert BANK_REVERSAL_DEG == 10.0
    assert bank_reversals([b * DEG for b in banks_deg]) == expected


def test_bank_reversal_threshold_is_a_parameter() -> None:
    assert bank_reversals([4.0 * DEG, -4.0 * DEG], threshold_deg=5.0) == 1


# -- position NEES --------------------------------------------------------------------

def test_position_nees_by_hand() -> None:
    # e = (1, 2), P = diag(1, 4): 1^2 / 1 + 2^2 / 4 = 2
    cov = np.diag([1.0, 4.0, 9.0, 9.0])
    mean = np.array([11.0, 22.0, 5.0, -5.0])
    assert position_nees(mean, cov, np.array([10.0, 20.0])) == pytest.approx(2.0)
    # correlated: P = [[2, 1], [1, 2]], e = (1, 1): e^T P^-1 e = 2/3
    p = np.array([[2.0, 1.0], [1.0, 2.0]])
    assert position_nees(np.ones(2), p, np.zeros(2)) == pytest.approx(2.0 / 3.0)
    assert position_nees(np.ones(2), np.zeros((2, 2)), np.zeros(2)) == math.inf
