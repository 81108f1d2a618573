"""MAVSDK (the native ``mavsdk`` binding), a real ground-station client, discovers the sim
autopilot over UDP on 127.0.0.1 and reads its telemetry, for the kinematic vehicle and
for the 6-DoF JSBSim aircraft (``physical-jsbsim``)."""

from __future__ import annotations

import asyncio
import math
import subprocess
import sys
from pathlib import Path

import pytest

from companion.demo import free_udp_port
from sim_autopilot.testing.processes import child_env, scenario_file

mavsdk = pytest.importorskip("mavsdk")  # a declared test dependency; CI installs it

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.telemetry.telemetry import TelemetryAsync  # noqa: E402


async def first(stream):  # type: ignore[no-untyped-def]
    async for item in stream:
        return item
    raise AssertionError("the stream ended")


async def telemetry_of(scenario_path: Path, port: int) -> dict[str, object]:
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{port}")
        sim = subprocess.Popen(
            [sys.executable, "-m", "sim_autopilot", "--mavlink", f"udpout:127.0.0.1:{port}",
             "--scenario", str(scenario_path), "--seed", "1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=child_env())
        try:
            autopilot = await m.first_autopilot(timeout_s=30.0)
            assert autopilot is not None, "MAVSDK found no autopilot"
            tel = TelemetryAsync(autopilot)
            return {
                "position": await asyncio.wait_for(first(tel.subscribe_position()), 20),
                "armed": await asyncio.wait_for(first(tel.subscribe_armed()), 20),
                "attitude": await asyncio.wait_for(first(tel.subscribe_attitude_euler()), 20),
            }
        finally:
            sim.kill()
            sim.wait(10)


@pytest.mark.sitl
@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", ["reference", "physical-jsbsim"])
def test_mavsdk_sees_the_aircraft(tmp_path: Path, name: str) -> None:
    if name == "physical-jsbsim":
        pytest.importorskip("jsbsim")  # the declared optional extra; the test extra has it
    path, scenario = scenario_file(tmp_path, name, duration_s=60.0)
    seen = asyncio.run(telemetry_of(path, free_udp_port()))
    pos = seen["position"]
    north, east, _ = scenario.origin.frame.to_ned(pos.latitude_deg, pos.longitude_deg)
    assert math.hypot(north - scenario.uav.north, east - scenario.uav.east) < 300.0
    assert pos.relative_altitude_m == pytest.approx(scenario.uav.altitude_m, abs=5.0)
    assert seen["armed"] is True
    assert abs(seen["attitude"].roll_deg) <= scenario.uav.limits.bank_max_deg + 3.0
