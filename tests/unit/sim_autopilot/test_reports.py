"""The sim's scoring of the companion's estimates (sim_autopilot/reports.py): each
decision's FOLLOW_TARGET once (docs/conventions.md, Metrics), a duplicated datagram not twice."""

from __future__ import annotations

import numpy as np
import pytest

from companion.mavlink.message import Message
from companion.mavlink.messages import follow_target_fields
from companion.types import TargetEstimate
from sim_autopilot.mavlink.reports import CompanionReports, TruthHistory
from sim_autopilot.world.scenario import load_scenario
from sim_autopilot.world.world import World


def estimate(world: World, t_ms: int, north: float) -> Message:
    est = TargetEstimate(t_ms * 1e-3, np.array([north, 0.0, 0.0, 0.0]), np.eye(4))
    fields = follow_target_fields(est, world.scenario.origin.frame, t_ms, 0.0)
    return Message("FOLLOW_TARGET", fields, src_system=1, src_component=191)


def test_a_duplicated_estimate_is_scored_once_a_new_one_at_the_same_stamp_is_not_lost() -> None:
    world = World(load_scenario("reference"), 0)
    truth = TruthHistory()
    for k in range(3):
        truth.record(float(k), 0.0, 0.0)  # the target at the origin
    reports = CompanionReports(world, truth)
    reports.observe(estimate(world, 1000, 10.0))
    reports.observe(estimate(world, 1000, 10.0))  # the link's duplicate
    reports.observe(estimate(world, 2000, 4.0))
    reports.observe(estimate(world, 2000, 6.0))  # another estimate at that stamp
    errors = world.metrics.distance_errors
    assert errors == pytest.approx([10.0, 4.0, 6.0], abs=0.02)
    assert reports.estimates_received == 4 and reports.estimates_repeated == 1
