"""The GUID_* parameters through the running service on an in-process bus: a ground
station (system 255) lists, reads and sets them; a change applies from the next
decision (noted in its record); a refused value echoes the old one; GUID_ENABLE 0
stops every forced roll at once."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest

from companion.decision_log import DecisionRecord
from companion.mavlink.message import Message
from companion.testing.fake_autopilot import attitude, named, statustext
from companion.testing.harness import on_bus
from companion.testing.site import field_config
from companion.types import UAVState

pytestmark = pytest.mark.timeout(60)
UAV0 = UAVState(-200.0, -100.0, 20.0, math.pi / 2)
GCS = 255


def param_set(name: str, value: float, comp: int = 191) -> dict[str, Any]:
    return {"target_system": 1, "target_component": comp, "param_id": name,
            "param_value": value, "param_type": 9}


async def decided(records: list[DecisionRecord], n: int, timeout: float = 10.0) -> None:
    """Wait until ``n`` decisions were recorded."""
    for _ in range(int(timeout / 0.02)):
        if len(records) >= n:
            return
        await asyncio.sleep(0.02)
    raise AssertionError(f"{len(records)} decisions, not {n}")


def value_of(name: str) -> Any:
    return lambda m: m.name == "PARAM_VALUE" and str(m["param_id"]).rstrip("\x00") == name


async def test_a_ground_station_lists_reads_and_sets_the_parameters() -> None:
    records: list[DecisionRecord] = []
    async with on_bus(field_config(), sinks=(records.append,), heartbeat=True) as (svc, ap):
        await ap.expect(statustext("policy=hierarchical"))
        ap.send("PARAM_REQUEST_LIST", {"target_system": 1, "target_component": 191},
                sysid=GCS, comp=190)
        values = [await ap.expect(named("PARAM_VALUE")) for _ in range(len(svc.params.defs))]
        got = {str(m["param_id"]).rstrip("\x00"): m for m in values}
        assert {"GUID_ENABLE", "GUID_POLICY", "GUID_HORIZON", "GUID_MARGIN"} <= set(got)
        assert got["GUID_POLICY"]["param_value"] == 2.0 and got["GUID_POLICY"]["param_type"] == 6
        assert got["GUID_MARGIN"]["param_type"] == 9
        assert sorted(m["param_index"] for m in values) == list(range(len(values)))
        ap.send("PARAM_REQUEST_READ", {"target_system": 1, "target_component": 191,
                                       "param_id": "GUID_HORIZON", "param_index": -1},
                sysid=GCS, comp=190)
        assert (await ap.expect(value_of("GUID_HORIZON")))["param_value"] == 5.0

        uav = await ap.fly_decided(UAV0, 2)
        ap.send("PARAM_SET", param_set("GUID_POLICY", 3.0), sysid=GCS, comp=190)
        assert (await ap.expect(value_of("GUID_POLICY")))["param_value"] == 3.0
        assert svc.step.policy_name == "hierarchical"  # not before the next decision
        await ap.fly_decided(uav, 2, start_ms=2000)
        await ap.expect(statustext("policy=constrained"))
        assert svc.step.policy_name == "constrained"
        assert records[2].notes == ("GUID_POLICY=3 (guidance.policy = constrained)",)
        assert records[3].notes == ()


async def test_a_bad_value_is_refused_and_the_old_one_echoed() -> None:
    async with on_bus(field_config(), heartbeat=True) as (svc, ap):
        ap.send("PARAM_SET", param_set("GUID_HORIZON", 99.0), sysid=GCS, comp=190)
        echo = await ap.expect(value_of("GUID_HORIZON"))
        assert echo["param_value"] == 5.0
        await ap.expect(statustext("GUID_HORIZON 99 refused: must be <= 50"))
        ap.send("PARAM_SET", param_set("GUID_POLICY", 2.5), sysid=GCS, comp=190)
        assert (await ap.expect(value_of("GUID_POLICY")))["param_value"] == 2.0
        assert svc.params.take_change() is None


async def test_another_components_parameters_are_not_answered() -> None:
    async with on_bus(field_config(), heartbeat=True) as (_svc, ap):
        ap.send("PARAM_SET", param_set("GUID_POLICY", 3.0, comp=1), sysid=GCS, comp=190)
        ap.send("PARAM_SET", param_set("NOT_OURS", 1.0), sysid=GCS, comp=190)
        ap.send("PARAM_REQUEST_LIST", {"target_system": 7, "target_component": 0},
                sysid=GCS, comp=190)
        msgs: list[Message] = await ap.drain(0.5)
        assert not [m for m in msgs if m.name == "PARAM_VALUE"]


async def test_guid_enable_0_stops_the_forced_roll_at_once() -> None:
    records: list[DecisionRecord] = []
    async with on_bus(field_config(), sinks=(records.append,), heartbeat=True) as (svc, ap):
        uav = await ap.fly_decided(UAV0, 2)
        assert svc.vehicle.state.hold is not None
        ap.send("PARAM_SET", param_set("GUID_ENABLE", 0.0), sysid=GCS, comp=190)
        assert (await ap.expect(value_of("GUID_ENABLE")))["param_value"] == 0.0
        assert svc.vehicle.state.hold is None  # released now, not at the next decision
        assert svc.vehicle.authority().reason == "GUID_ENABLE=0"
        late = [m for m in await ap.drain(0.4) if m.name == "SET_ATTITUDE_TARGET"]
        assert late == []
        for k in range(2, 4):
            ap.step(k * 1000, uav)
            await decided(records, k + 1)
        await ap.expect(statustext("IDLE: GUID_ENABLE=0"))
        msgs = await ap.drain(0.5)
        assert not [m for m in msgs if attitude(2000)(m) or attitude(3000)(m)]
        assert [r.commanded for r in records] == [True, True, False, False]
        assert records[2].notes == ("GUID_ENABLE=0 (runtime.enable = False)",)
        ap.send("PARAM_SET", param_set("GUID_ENABLE", 1.0), sysid=GCS, comp=190)
        await ap.expect(value_of("GUID_ENABLE"))
        ap.step(4000, uav)
        await ap.expect(attitude(4000))
