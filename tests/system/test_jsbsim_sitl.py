"""The SITL loop on the 6-DoF JSBSim aircraft: ``physical-jsbsim`` (slant radar at 120 m,
GNSS error, wind, the J3Cub under ArduPlane-like inner loops), sim and companion as
processes over UDP in lockstep. The companion must fly it as it flies the kinematic
vehicle: nearly every decision applied, the target tracked, the no-fly zone kept clear."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_autopilot.testing.processes import ProcessLoop

pytest.importorskip("jsbsim")  # the declared optional extra; the test extra installs it


@pytest.mark.sitl
@pytest.mark.timeout(240)
def test_the_companion_flies_the_jsbsim_aircraft(tmp_path: Path) -> None:
    with ProcessLoop(tmp_path, "physical-jsbsim", seed=0, policy="constrained") as loop:
        s = loop.finish(180)
    decisions = s["decisions_applied"] + s["decisions_missed"]
    assert decisions >= 140
    assert s["decisions_applied"] >= 0.95 * decisions, loop.log("companion")
    assert s["nofly_waypoints"] == 0
    # Tracking, not merely flying: the slant radar at 120 m keeps the error to metres.
    assert s["mean_distance_error_m"] < 20.0, loop.log("companion")
