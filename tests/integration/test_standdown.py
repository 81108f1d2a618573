"""The companion stands down (no commands, IDLE with the reason, one STATUSTEXT) while
the autopilot reports a fence breach, while it is in a failsafe (HEARTBEAT
``system_status`` CRITICAL), and in a GUIDED the fence entered; it commands again only
after a fresh hand-over (out of GUIDED and back in). In-process over a VirtualBus."""

from __future__ import annotations

import math
from typing import Any

import pytest

from companion.mavlink import constants as mc
from companion.testing.fake_autopilot import FakeAutopilot, attitude, fly, named, statustext
from companion.testing.harness import on_bus as running
from companion.testing.site import field_config as make_config
from companion.types import UAVState

pytestmark = pytest.mark.timeout(60)
UAV0 = UAVState(-200.0, -100.0, 20.0, math.pi / 2)


def fence_status(breached: bool) -> dict[str, int]:
    return {"breach_status": int(breached), "breach_count": int(breached), "breach_type": 0,
            "breach_time": 0, "breach_mitigation": 0}


async def tracking(ap: FakeAutopilot, seconds: int) -> UAVState:
    """Fly ``seconds`` decisions in GUIDED, each commanded; the UAV after them."""
    uav = UAV0
    ap.heartbeat()
    for k in range(seconds):
        ap.step(k * 1000, uav)
        await ap.expect(attitude(k * 1000))
        uav = fly(uav, 1.0)
    return uav


async def idle_steps(ap: FakeAutopilot, uav: UAVState, start_s: int, seconds: int,
                     **heartbeat: Any) -> UAVState:
    """``seconds`` decisions with the given heartbeat; none may be commanded."""
    for k in range(start_s, start_s + seconds):
        ap.heartbeat(**heartbeat)
        ap.step(k * 1000, uav)
        await ap.drain(0.15)
        uav = fly(uav, 1.0)
    return uav


def attitudes_after(ap: FakeAutopilot, t_ms: int) -> list[int]:
    return [int(m["time_boot_ms"]) for m in ap.received
            if m.name == "SET_ATTITUDE_TARGET" and m["time_boot_ms"] >= t_ms]


async def resumes_after_handover(ap: FakeAutopilot, uav: UAVState, start_s: int) -> None:
    ap.heartbeat(mode=mc.PLANE_MODE_LOITER)
    ap.step(start_s * 1000, uav)
    await ap.drain(0.15)
    ap.heartbeat()
    t_ms = (start_s + 1) * 1000
    ap.step(t_ms, fly(uav, 1.0))
    await ap.expect(attitude(t_ms))


async def test_fence_breach_stands_down_until_a_fresh_handover() -> None:
    async with running(make_config()) as (service, ap):
        uav = await tracking(ap, 3)
        ap.send("FENCE_STATUS", fence_status(True))
        uav = await idle_steps(ap, uav, 3, 3)
        ap.send("FENCE_STATUS", fence_status(False))  # back inside: still in the fence's hands
        uav = await idle_steps(ap, uav, 6, 2)
        assert not attitudes_after(ap, 3000)
        assert service.mode == "IDLE" and service.loop.announcer.reason == "fence breach"
        assert ap.texts().count("IDLE: fence breach") == 1
        await resumes_after_handover(ap, uav, 8)


async def test_critical_system_status_stands_down_until_a_fresh_handover() -> None:
    async with running(make_config()) as (_, ap):
        uav = await tracking(ap, 2)
        uav = await idle_steps(ap, uav, 2, 3, system_status=mc.MAV_STATE_CRITICAL)
        uav = await idle_steps(ap, uav, 5, 2)  # the failsafe cleared, still GUIDED
        assert not attitudes_after(ap, 2000)
        assert ap.texts().count("IDLE: autopilot critical") == 1
        await resumes_after_handover(ap, uav, 7)


async def test_guided_entered_by_the_fence_is_no_handover() -> None:
    async with running(make_config()) as (_, ap):
        ap.heartbeat(mode=mc.PLANE_MODE_AUTO)
        ap.step(0, UAV0)
        await ap.expect(statustext("IDLE: not GUIDED"))
        ap.send("FENCE_STATUS", fence_status(True))
        uav = await idle_steps(ap, fly(UAV0, 1.0), 1, 3)  # FENCE_ACTION 6: into GUIDED
        assert not attitudes_after(ap, 0)
        assert ap.texts().count("IDLE: GUIDED entered by the fence") == 1
        ap.send("FENCE_STATUS", fence_status(False))
        await resumes_after_handover(ap, uav, 4)


async def test_fence_status_and_adsb_streams_are_requested() -> None:
    async with running(make_config()) as (_, ap):
        ap.heartbeat()
        await ap.expect(named("COMMAND_LONG", command=mc.MAV_CMD_SET_MESSAGE_INTERVAL,
                              param1=float(mc.MSG_ID_ADSB_VEHICLE)))
        ids = {int(m["param1"]) for m in ap.received if m.name == "COMMAND_LONG"
               and m["command"] == mc.MAV_CMD_SET_MESSAGE_INTERVAL}
        assert {mc.MSG_ID_FENCE_STATUS, mc.MSG_ID_ADSB_VEHICLE, mc.MSG_ID_ATTITUDE,
                mc.MSG_ID_VFR_HUD} <= ids


def param_value(name: str, value: float) -> dict[str, object]:
    return {"param_id": name, "param_value": value, "param_type": 9, "param_count": 1000,
            "param_index": 0}


async def test_autopilot_limits_are_read_and_intersected() -> None:
    async with running(make_config()) as (service, ap):
        ap.heartbeat()
        await ap.expect(named("PARAM_REQUEST_READ", param_id="AIRSPEED_MAX"))
        for name, value in (("AIRSPEED_MIN", 12.0), ("AIRSPEED_MAX", 22.0),
                            ("ROLL_LIMIT_DEG", 35.0), ("STALL_PREVENTION", 1.0),
                            ("Q_ENABLE", 0.0)):
            ap.send("PARAM_VALUE", param_value(name, value))
        await ap.drain(0.1)
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        lim = service.step.config.limits
        assert lim.speed_max == 22.0 and lim.bank_max == pytest.approx(math.radians(25.0))
        speeds = [m["param2"] for m in ap.received if m.name == "COMMAND_INT"
                  and m["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED]
        assert speeds and max(speeds) <= 22.0 + 1e-4


async def test_a_quadplane_guiding_as_vtol_is_refused() -> None:
    async with running(make_config()) as (_, ap):
        ap.heartbeat()
        ap.send("PARAM_VALUE", param_value("Q_ENABLE", 1.0))
        ap.send("PARAM_VALUE", param_value("Q_GUIDED_MODE", 1.0))
        await ap.expect(statustext("FAULT QuadPlane Q_GUIDED_MODE=1"))
        await idle_steps(ap, UAV0, 0, 2)
        assert not attitudes_after(ap, 0)
        assert "IDLE: QuadPlane Q_GUIDED_MODE=1: not commanding" in ap.texts()
