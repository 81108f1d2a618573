"""Tracking from a GPS beacon, the sim autopilot and the companion as real processes over
UDP on 127.0.0.1: the sim relays the target's beacon (GLOBAL_POSITION_INT from system
42, its own boot clock, no radar) on the autopilot's link, the companion runs with
``target.source: beacon`` (derived from the scenario) and tracks the target from it;
the lockstep run agrees with the in-process campaign's run of the same seed.

Agreement: the beacon's reports are placed on the autopilot clock from arrival times
(companion/vehicle/beacon.py), which in lockstep are wall-clock times of a sim running
faster than real time; a report relayed a little more than half a millisecond before
its instant's position is placed 1 ms early, which moves the estimate by about 1.5 cm.
So the mean distance error agrees within 2 % (not to rounding, as for radar)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from companion.config import load_config
from companion.decision_log import read_decisions
from sim_autopilot.runs.inprocess import run_one
from sim_autopilot.testing.processes import ProcessLoop

pytestmark = pytest.mark.sitl

SEED = 3
POLICY = "hierarchical"
DURATION_S = 30.0
STEPS = 30


def in_process(loop: ProcessLoop, overrides: dict[str, Any]) -> dict[str, Any]:
    config = load_config(None, overrides).guidance_config()
    return dict(run_one(loop.scenario, POLICY, SEED, config).metrics)


@pytest.mark.timeout(180)
def test_the_companion_tracks_the_target_from_its_beacon(tmp_path: Path,
                                                        loops: list[ProcessLoop]) -> None:
    loop = ProcessLoop(tmp_path, "beacon", duration_s=DURATION_S, seed=SEED, policy=POLICY,
                       log_dir=tmp_path / "logs")
    loops.append(loop)
    assert loop.overrides["target.source"] == "beacon"
    assert loop.overrides["target.beacon_system_id"] == 42
    summary = loop.finish(timeout=150)
    assert summary["decisions_missed"] == 0
    assert summary["decisions_applied"] == STEPS
    std = 5.0
    assert summary["mean_distance_error_m"] < std  # a raw fix's mean error is 1.25 std
    (run_dir,) = (tmp_path / "logs").iterdir()
    rows = read_decisions(run_dir / "decisions.jsonl")
    assert len(rows) == STEPS
    assert all(r["target"] is not None for r in rows)  # a fix from the first instant
    ref = in_process(loop, loop.overrides)
    assert summary["mean_distance_error_m"] == pytest.approx(
        ref["mean_distance_error_m"], rel=0.02)
    assert summary["nofly_waypoints"] == ref["nofly_waypoints"]


@pytest.mark.timeout(120)
def test_in_real_time_at_10x_the_beacon_is_placed_by_the_nearest_position(
        tmp_path: Path, loops: list[ProcessLoop]) -> None:
    """Free-running at 10x the sim's clock outruns the companion's tenfold: a beacon
    report placed by the latest autopilot position instead of the one beside it would
    be up to 0.9 s late (13 m at 15 m/s)."""
    loop = ProcessLoop(tmp_path, "beacon", duration_s=DURATION_S, seed=SEED, policy=POLICY,
                       lockstep=False, speedup=10.0)
    loops.append(loop)
    summary = loop.finish(timeout=90)
    assert summary["decisions_applied"] >= STEPS // 2
    # Placed by the nearest position: 3-7 m (the free run's jitter, worse on a loaded
    # machine); by the latest position instead, about 15 m.
    assert summary["mean_distance_error_m"] < 10.0
