"""The autopilot's limits read at start and intersected with the companion's (marked
``sitl``): the reference scenario with ArduPlane's AIRSPEED_MAX at 22 m/s and the
default field limits (speed_max 30): no airspeed demand above 22, none refused."""

from __future__ import annotations

import itertools
from importlib import resources
from pathlib import Path

import pytest
import yaml

from sim_autopilot.testing.rig import Clock, Rig

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(120)]


def slow_scenario(directory: Path) -> Path:
    text = (resources.files("sim_autopilot") / "scenarios" / "reference.yaml").read_text()
    data = yaml.safe_load(text)
    data["name"] = "reference-airspeed-max-22"
    data["duration_s"] = 60
    data["autopilot_params"]["AIRSPEED_MAX"] = 22
    path = directory / "slow.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


async def test_no_airspeed_demand_above_the_autopilots_max(tmp_path: Path) -> None:
    async with Rig(tmp_path, scenario=str(slow_scenario(tmp_path)),
                   clock=Clock(lockstep=True, decision_timeout_s=2.0)) as rig:
        assert rig.overrides["vehicle.speed_max"] == 30
        await rig.start()
        s = await rig.wait_sim(timeout=200)
        await rig.stop_companion()
    assert s["decisions_missed"] == 0
    assert 0.0 < s["max_airspeed_cmd_mps"] <= 22.0 + 1e-3
    assert not [k for k in s["commands_rejected"] if k.startswith("cmd_178_")]


async def test_without_guided_change_speed_airspeeds_go_as_do_change_speed(
        tmp_path: Path) -> None:
    """An ArduPlane built without the GUIDED slew commands answers GUIDED_CHANGE_SPEED
    UNSUPPORTED; the companion then sends DO_CHANGE_SPEED, which the autopilot takes."""
    from companion.mavlink import constants as mc
    from companion.mavlink.outbox import SPEED_QUANTUM_MPS
    from sim_autopilot.testing.faultproxy import TO_SERVER

    text = (resources.files("sim_autopilot") / "scenarios" / "reference.yaml").read_text()
    data = yaml.safe_load(text)
    data["duration_s"] = 40
    data["autopilot_params"]["SIM_GUIDED_SLEW"] = 0
    path = tmp_path / "no-slew.yaml"
    path.write_text(yaml.safe_dump(data))
    async with Rig(tmp_path, scenario=str(path),
                   clock=Clock(lockstep=True, decision_timeout_s=2.0)) as rig:
        await rig.start()
        s = await rig.wait_sim(timeout=200)
        await rig.stop_companion()
        sent = [m for _, m in rig.messages(TO_SERVER, mc.MSG_ID_COMMAND_LONG)
                if m["command"] == mc.MAV_CMD_DO_CHANGE_SPEED]
        guided = [m for _, m in rig.messages(TO_SERVER, mc.MSG_ID_COMMAND_INT)
                  if m["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED]
    assert s["decisions_missed"] == 0
    assert len(guided) <= 2  # refused once (and perhaps once in flight), then never again
    values = [float(m["param2"]) for m in sent]
    assert values  # from then on, only on a change (a retry repeats the value)
    moves = [abs(b - a) for a, b in itertools.pairwise(values) if b != a]
    assert all(d > SPEED_QUANTUM_MPS for d in moves)
    assert len(moves) < 30  # not one a decision
    assert all(m["param1"] == 0 and 12.0 <= m["param2"] <= 30.0 for m in sent)  # airspeed
    assert not [k for k in s["commands_rejected"] if k.startswith("cmd_178_")]
