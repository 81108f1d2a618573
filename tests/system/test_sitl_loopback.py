"""The sim autopilot and the companion as real processes over UDP on 127.0.0.1.

Lockstep on the reference scenario: no no-fly waypoint, no missed decision, and the
per-run metrics equal to the in-process campaign's run of the same seed and policy.
Tolerance: both paths see identical wire values, so the runs agree to float rounding
when the sim and the in-process loop apply setpoints alike (observed: exact for
``hierarchical``). We still allow a little slack for the sim's airspeed handling of a
zero ramp rate (``accel == 0`` means "at once" in the sim's GUIDED machine, "hold" in
the in-process dynamics), which can nudge a run by millimetres that the optimiser may
amplify: mean distance error within 5 % (or 0.05 m), waypoint counts within 2,
minimum no-fly clearance within 5 m. Then the same loop in real time at 10x.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest

from companion.config import load_config
from sim_autopilot.runs.inprocess import run_one
from sim_autopilot.testing.processes import ProcessLoop
from sim_autopilot.world.scenario import load_scenario

pytestmark = pytest.mark.sitl

SEED = 1
POLICY = "hierarchical"
# The in-process campaign passes every value through the same wire encoders and
# decoders (degE7, cm/s, float32) and the same GUIDED mode machine as the MAVLink
# run, so the two agree to rounding: the only slack is for float summation order.
DIST_RTOL, DIST_ATOL = 1e-9, 1e-9
COUNT_TOL = 0
CLEARANCE_ATOL = 1e-6


def per_run_in_process(policy: str, seed: int, overrides: dict[str, Any]) -> dict[str, Any]:
    """The in-process campaign's metrics of the run (same guidance config as the companion)."""
    scenario = load_scenario("reference")
    config = load_config(None, overrides).guidance_config()
    return dict(run_one(scenario, policy, seed, config).metrics)


@pytest.mark.timeout(240)
def test_lockstep_matches_the_in_process_campaign(tmp_path: Path,
                                                 loops: list[ProcessLoop]) -> None:
    t0 = time.monotonic()
    loop = ProcessLoop(tmp_path, seed=SEED, policy=POLICY, log_dir=tmp_path / "logs")
    loops.append(loop)
    summary = loop.finish(timeout=200)
    wall = time.monotonic() - t0
    assert summary["policy"] == POLICY
    assert summary["nofly_waypoints"] == 0
    assert summary["decisions_missed"] == 0
    ref = per_run_in_process(POLICY, SEED, loop.overrides)
    # A decision whose bank the shield could not verify sends none (it says so last):
    # as many as the in-process run's, the rest applied.
    assert summary["decisions_released"] == ref["shield_fell_back"]
    assert summary["decisions_applied"] == 150 - ref["shield_fell_back"]
    assert summary["estimates_received"] == 150
    assert summary["commands_rejected"] == {}
    # The forced roll lapses into ArduPlane's loiter only after released decisions.
    assert summary["guided_timeouts"] <= summary["decisions_released"]
    assert summary["max_abs_bank_deg_applied"] <= 35.0 + 1e-4
    assert summary["mean_distance_error_m"] == pytest.approx(
        ref["mean_distance_error_m"], rel=DIST_RTOL, abs=DIST_ATOL)
    assert abs(summary["danger_waypoints"] - ref["danger_waypoints"]) <= COUNT_TOL
    assert abs(summary["nofly_waypoints"] - ref["nofly_waypoints"]) <= COUNT_TOL
    assert summary["min_nofly_clearance_m"] == pytest.approx(
        ref["min_nofly_clearance_m"], abs=CLEARANCE_ATOL)
    # The companion's own logs: a run directory with its decisions and a tlog.
    (run_dir,) = (tmp_path / "logs").iterdir()
    lines = (run_dir / "decisions.jsonl").read_text().splitlines()
    assert len(lines) == 150
    assert (run_dir / "mavlink.tlog").stat().st_size > 0
    assert wall < 200


@pytest.mark.timeout(120)
def test_real_time_at_10x_keeps_out_of_no_fly_zones(tmp_path: Path,
                                                    loops: list[ProcessLoop]) -> None:
    loop = ProcessLoop(tmp_path, seed=SEED, policy=POLICY, lockstep=False, speedup=10.0,
                       log_dir=tmp_path / "logs")
    loops.append(loop)
    summary = loop.finish(timeout=90)  # 150 s of scenario in 15 s
    assert summary["policy"] == POLICY
    assert summary["nofly_waypoints"] == 0
    assert summary["decisions_applied"] >= 75  # most instants decided despite 0.1 s periods
    # The forced roll lapses into ArduPlane's loiter only after decisions that sent no
    # bank (the shield found no verified backup), as the companion's decision log says.
    (run_dir,) = (tmp_path / "logs").iterdir()
    records = [json.loads(ln) for ln in (run_dir / "decisions.jsonl").read_text().splitlines()]
    released = sum(1 for r in records if r.get("shield") == "fell back")
    assert summary["guided_timeouts"] <= released
    assert summary["max_abs_bank_deg_applied"] <= 35.0 + 1e-4
