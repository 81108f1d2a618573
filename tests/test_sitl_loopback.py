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
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

pytestmark = pytest.mark.sitl

runner = pytest.importorskip("sim_autopilot.runner")
scenario_mod = pytest.importorskip("sim_autopilot.scenario")

from companion.config import load_config, nested_overrides  # noqa: E402
from companion.demo import free_udp_port, scenario_overrides  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SEED = 1
POLICY = "hierarchical"
# The in-process campaign passes every value through the same wire encoders and
# decoders (degE7, cm/s, float32) and the same GUIDED mode machine as the MAVLink
# run, so the two agree to rounding: the only slack is for float summation order.
DIST_RTOL, DIST_ATOL = 1e-9, 1e-9
COUNT_TOL = 0
CLEARANCE_ATOL = 1e-6


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), e.get("PYTHONPATH")) if p)
    return e


class Loop:
    """One sim + companion pair of processes, killed if a test leaves them running."""

    def __init__(self, tmp: Path, *, lockstep: bool, speedup: float = 1.0,
                 policy: str = POLICY, seed: int = SEED) -> None:
        self.tmp = tmp
        self.summary = tmp / "summary.json"
        scenario = scenario_mod.load_scenario("reference")
        self.overrides = {**scenario_overrides(scenario), "guidance.policy": policy}
        cfg_path = tmp / "field.yaml"
        cfg_path.write_text(yaml.safe_dump(nested_overrides(self.overrides)))
        port = free_udp_port()
        clock = ["--lockstep"] if lockstep else ["--speedup", str(speedup)]
        self.sim_log = open(tmp / "sim.log", "wb")  # noqa: SIM115
        self.comp_log = open(tmp / "companion.log", "wb")  # noqa: SIM115
        self.sim = subprocess.Popen(
            [sys.executable, "-m", "sim_autopilot", "--mavlink", f"udpin:127.0.0.1:{port}",
             "--scenario", "reference", "--seed", str(seed), "--summary", str(self.summary),
             *clock], stdout=self.sim_log, stderr=subprocess.STDOUT, env=env(), cwd=tmp)
        self.companion = subprocess.Popen(
            [sys.executable, "-m", "companion", "--mavlink", f"udpout:127.0.0.1:{port}",
             "--config", str(cfg_path), "--log-dir", str(tmp / "logs")],
            stdout=self.comp_log, stderr=subprocess.STDOUT, env=env(), cwd=tmp)

    def finish(self, timeout: float) -> dict[str, Any]:
        """Wait for the sim to end, stop the companion by SIGTERM; the sim's summary."""
        assert self.sim.wait(timeout) == 0, (self.tmp / "sim.log").read_text()
        self.companion.send_signal(signal.SIGTERM)
        assert self.companion.wait(15) == 0, (self.tmp / "companion.log").read_text()
        return dict(json.loads(self.summary.read_text()))

    def kill(self) -> None:
        for proc in (self.sim, self.companion):
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
        self.sim_log.close()
        self.comp_log.close()


@pytest.fixture
def loops() -> Iterator[list[Loop]]:
    made: list[Loop] = []
    yield made
    for loop in made:
        loop.kill()


def per_run_in_process(policy: str, seed: int, overrides: dict[str, Any]) -> dict[str, Any]:
    """The in-process campaign's metrics of the run (same guidance config as the companion)."""
    try:
        from sim_autopilot.campaign import run_one
    except ImportError:
        from sim_autopilot.inprocess import run_one
    scenario = scenario_mod.load_scenario("reference")
    config = load_config(None, overrides).guidance_config()
    result: Any = run_one(scenario, policy, seed, config)
    return dict(result.metrics if hasattr(result, "metrics") else result)


@pytest.mark.timeout(240)
def test_lockstep_matches_the_in_process_campaign(tmp_path: Path, loops: list[Loop]) -> None:
    t0 = time.monotonic()
    loop = Loop(tmp_path, lockstep=True)
    loops.append(loop)
    summary = loop.finish(timeout=200)
    wall = time.monotonic() - t0
    assert summary["policy"] == POLICY
    assert summary["nofly_waypoints"] == 0
    assert summary["decisions_missed"] == 0
    assert summary["decisions_applied"] == 150
    assert summary["estimates_received"] == 150
    assert summary["commands_rejected"] == {}
    assert summary["guided_timeouts"] == 0
    assert summary["max_abs_bank_deg_applied"] <= 35.0 + 1e-4
    ref = per_run_in_process(POLICY, SEED, loop.overrides)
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
def test_real_time_at_10x_keeps_out_of_no_fly_zones(tmp_path: Path, loops: list[Loop]) -> None:
    loop = Loop(tmp_path, lockstep=False, speedup=10.0)
    loops.append(loop)
    summary = loop.finish(timeout=90)  # 150 s of scenario in 15 s
    assert summary["policy"] == POLICY
    assert summary["nofly_waypoints"] == 0
    assert summary["decisions_applied"] >= 75  # most instants decided despite 0.1 s periods
    assert summary["guided_timeouts"] == 0
    assert summary["max_abs_bank_deg_applied"] <= 35.0 + 1e-4
