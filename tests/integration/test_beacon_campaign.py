"""A campaign on a beacon scenario reports the error against the beacon's own noise
(sim_autopilot/campaign.py: beacon_noise), and only there."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sim_autopilot.runs.campaign import run_campaign
from sim_autopilot.world.scenario import load_scenario


def test_the_error_is_reported_in_units_of_the_beacon_std(tmp_path: Path) -> None:
    scenario = load_scenario("beacon").model_copy(update={"duration_s": 15.0})
    summary = run_campaign(scenario, ["none"], 2, 0, tmp_path, progress=False, plots=False)
    assert summary["beacon_std_m"] == 5.0
    assert summary["beacon_fix_error_m"] == pytest.approx(5.0 * math.sqrt(math.pi / 2))
    pol = summary["policies"]["none"]
    assert pol["error_over_beacon_std"] == pytest.approx(pol["mean_distance_error_m"] / 5.0)
    assert pol["error_over_beacon_std"] < 1.25  # the filter beats a raw fix
    assert "Mean distance error / beacon std: none" in (tmp_path / "table.md").read_text()


def test_without_a_beacon_there_is_no_beacon_column(tmp_path: Path) -> None:
    scenario = load_scenario("reference").model_copy(update={"duration_s": 4.0})
    summary = run_campaign(scenario, ["none"], 1, 0, tmp_path, progress=False, plots=False)
    assert "beacon_std_m" not in summary
    assert "error_over_beacon_std" not in summary["policies"]["none"]
    assert "beacon" not in (tmp_path / "table.md").read_text()
