"""The guidance core: coasting without a track, stale decisions, the avoidance-only decision
with the target lost, and the modes as plain strings."""

from __future__ import annotations

import math

import pytest
from policy_problems import AVOID, COAST, NORTH, TRACK, ZONE_AHEAD, assert_within_limits

from companion.guidance import GuidanceConfig, GuidanceCore
from companion.types import Control, Mode, RadarMeasurement, UAVState, Zone


def test_core_coasts_without_a_track():
    core = GuidanceCore(GuidanceConfig())
    d = core.decide(0.0, NORTH, [])
    assert d.mode == COAST and d.control == Control(0.0, 0.0)


def test_core_tracks_then_marks_stale_decisions_coast():
    cfg = GuidanceConfig().with_guidance(policy="hierarchical")
    core = GuidanceCore(cfg)
    core.on_radar(RadarMeasurement(0.0, 500.0, 0.3), NORTH)
    d = core.decide(0.0, NORTH, [])
    assert d.mode == TRACK
    assert_within_limits(d, cfg.guidance.horizon)
    assert math.isfinite(d.info_gain)
    late = core.decide(cfg.tracker.stale_after_s + 1.0, NORTH, [])
    assert late.mode == COAST
    assert_within_limits(late, cfg.guidance.horizon)
    # avoidance still wins over a stale track
    avoid = core.decide(cfg.tracker.stale_after_s + 2.0, NORTH, [ZONE_AHEAD])
    assert avoid.mode == AVOID


def test_avoid_only_escapes_a_threat_without_a_target_and_is_none_when_clear():
    """With the target lost the service keeps the collision-cone escape: a zone dead
    ahead gets the hierarchical escape; with the cone clear there is nothing to do."""
    from companion.guidance import GuidanceConfig, GuidanceCore

    core = GuidanceCore(GuidanceConfig())
    uav = UAVState(0.0, 0.0, 20.0, 0.0)  # flying north
    ahead = Zone(7, 300.0, 0.0, 60.0, 120.0)
    d = core.avoid_only(0.0, uav, [ahead])
    assert d is not None and d.mode == "AVOID" and d.threats == (7,)
    assert abs(d.control.bank) == pytest.approx(core.config.limits.bank_max)
    beside = Zone(8, 0.0, 400.0, 60.0, 120.0)  # east of the UAV: not in the cone
    assert core.avoid_only(0.0, uav, [beside]) is None
    assert core.avoid_only(0.0, uav, []) is None


def test_modes_are_plain_strings_in_json():
    import json

    assert json.dumps({"mode": Mode.AVOID}) == '{"mode": "AVOID"}'
    assert f"{Mode.COAST}: radar stale" == "COAST: radar stale"
    assert Mode.TRACK == "TRACK" and Mode("IDLE") is Mode.IDLE
