"""MAVProxy, a real ground station, connects to sim-autopilot over UDP on 127.0.0.1.

Runs both as processes: the sim (``python -m sim_autopilot``) sends to
MAVProxy's ``udpin`` port; MAVProxy must see the vehicle armed in GUIDED, read a
position near the scenario origin, ArduPlane's parameters (a scenario override among
them) and the fence.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sim_autopilot.testing.processes import Output, mavproxy_path, stop
from sim_autopilot.world.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.mark.sitl
@pytest.mark.timeout(90)
@pytest.mark.parametrize("name", ["reference", "physical-jsbsim"])
def test_mavproxy_sees_guided_and_position(tmp_path: Path, name: str) -> None:
    mavproxy = mavproxy_path()
    if mavproxy is None:
        pytest.skip("mavproxy.py is not installed (pip install MAVProxy)")
    if name == "physical-jsbsim":
        pytest.importorskip("jsbsim")  # the declared optional extra; the test extra has it
    scenario = load_scenario(name)
    data = scenario.model_dump()
    data["duration_s"] = 14.0
    data["autopilot_params"]["AIRSPEED_MAX"] = 27  # a scenario override, served as ArduPlane's
    scn_file = tmp_path / "short.yaml"
    scn_file.write_text(yaml.safe_dump(data))
    port = free_udp_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}
    summary = tmp_path / "summary.json"

    gcs = subprocess.Popen(
        [sys.executable, mavproxy, f"--master=udpin:127.0.0.1:{port}", "--no-state",
         "--default-modules=param,fence,mode,cmdlong"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, cwd=tmp_path, env=env,
    )
    out = Output(gcs)
    sim = None
    try:
        assert out.wait_for(r"Waiting for heartbeat", 30), out.text
        sim = subprocess.Popen(
            [sys.executable, "-m", "sim_autopilot", "--mavlink",
             f"udpout:127.0.0.1:{port}", "--scenario", str(scn_file), "--seed", "4",
             "--summary", str(summary), "--fence"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env,
        )
        assert out.wait_for(r"Mode GUIDED", 20), out.text
        assert "ARMED" in out.text
        assert gcs.stdin is not None
        gcs.stdin.write("status GLOBAL_POSITION_INT\n")
        gcs.stdin.flush()
        match = out.wait_for(r"GLOBAL_POSITION_INT \{[^}]*lat : (-?\d+), lon : (-?\d+)", 10)
        assert match, out.text
        north, east, _ = scenario.origin.frame.to_ned(int(match[1]) * 1e-7, int(match[2]) * 1e-7)
        assert abs(north) < 1000 and abs(east) < 1000, (north, east)

        if name != "reference":  # the JSBSim aircraft: seen, in GUIDED, where it should be
            return
        gcs.stdin.write("fence list\n")
        gcs.stdin.flush()
        assert out.wait_for(r"5004 0 [-\d.]+ [-\d.]+ [-\d.]+ p1=80", 15), out.text
        assert out.wait_for(r"Received \d+ parameters", 15), out.text
        gcs.stdin.write("param show ROLL_LIMIT_DEG\n")
        gcs.stdin.flush()
        assert out.wait_for(r"ROLL_LIMIT_DEG\s+35", 15), out.text
        gcs.stdin.write("param show AIRSPEED_MAX\n")
        gcs.stdin.flush()
        assert out.wait_for(r"AIRSPEED_MAX\s+27", 15), out.text
        gcs.stdin.write("param show FENCE_ACTION\n")
        gcs.stdin.flush()
        assert out.wait_for(r"FENCE_ACTION\s+1", 15), out.text  # ArduPlane's default: RTL
        assert "ARSPD_FBW_MAX" not in out.text  # only today's names exist

        _, err = sim.communicate(timeout=40)
        assert sim.returncode == 0, err
        result = json.loads(summary.read_text())
        assert result["sim_time_s"] == pytest.approx(14.0)
        assert result["policy"] is None and result["decisions_applied"] == 0
    finally:
        if sim is not None:
            stop(sim)
        stop(gcs)
