"""The companion a demo (or any process test) starts is told the same radar and navigation
error as the in-process campaign's companion, so the two runs model the same sensor."""

from __future__ import annotations

import pytest

from companion.config import load_config, nested_overrides
from companion.demo import scenario_overrides
from sim_autopilot.world.nav_error import radar_model_for
from sim_autopilot.world.scenario import load_scenario


@pytest.mark.parametrize("name", ["reference", "physical", "physical-jsbsim"])
def test_the_demo_radar_model_is_the_campaigns(name: str) -> None:
    scenario = load_scenario(name)
    config = load_config(None, nested_overrides(scenario_overrides(scenario)))
    assert config.radar == radar_model_for(scenario)
