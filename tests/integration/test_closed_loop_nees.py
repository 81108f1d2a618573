"""Closed-loop consistency of the companion's target filter on the paper's reference
scenario: the campaign metric ``position_nees_mean`` (mean 2-D position NEES after the
first 20 s, expected 2) stays within [1, 4]."""

from __future__ import annotations

from sim_autopilot.runs.inprocess import run_one
from sim_autopilot.world.scenario import load_scenario


def test_reference_run_position_nees_is_consistent() -> None:
    """One run of the whole loop (the wire's rounding, the planner's shadowing
    geometry). Its NEES is about 1.5: a covariance twice too large, or three times too
    small, leaves the band. The unit-level check with a tight chi-square band is
    tests/unit/test_slant_tracker.py."""
    nees = run_one(load_scenario("reference"), "none", seed=0).metrics["position_nees_mean"]
    assert 1.0 <= nees <= 4.0, nees
