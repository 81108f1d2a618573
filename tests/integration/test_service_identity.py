"""The companion service and the vehicle's identity (companion/mavlink/identity.py).

In-process over a VirtualBus: a second autopilot system appearing mid-flight on the
link makes the companion stand down (IDLE with the reason, a STATUSTEXT, a log line,
no command), unless the system id is pinned. Over UDP on 127.0.0.1 (one process): a
``udpin`` companion whose autopilot falls silent learns the next one's identity from
that one's own stream, and never keeps the old system id.
"""

from __future__ import annotations

import asyncio
import logging

import pytest

from companion.mavlink.transports import UdpLink, open_link
from companion.service import mavlink_service
from companion.testing.fake_autopilot import WAIT, FakeAutopilot, named, statustext
from companion.testing.harness import on_bus
from companion.testing.site import field_config

pytestmark = pytest.mark.timeout(60)
CONFLICT = "IDLE: 2 autopilots (1, 7): pin system_id"


async def test_a_second_autopilot_mid_flight_makes_the_companion_stand_down(
        caplog: pytest.LogCaptureFixture) -> None:
    async with on_bus(field_config(), heartbeat=True) as (service, ap):
        uav = await ap.fly_decided(ap.uav_at(0), 3)
        with caplog.at_level(logging.WARNING, logger="companion.mavlink"):
            ap.heartbeat(sysid=7)  # another autopilot, heard on the same link,
            ap.position(3000, uav, sysid=7)  # with its own position stream
            ap.heartbeat()
            ap.step(3000, uav)
            await ap.expect(statustext(CONFLICT))
            await ap.expect(named("FOLLOW_TARGET", timestamp=3000))  # still reporting
            quiet = await ap.drain(0.5)
        assert not [m for m in quiet if m.name in ("SET_ATTITUDE_TARGET", "COMMAND_INT")]
        assert not [m for m in ap.received if m.name == "SET_ATTITUDE_TARGET"
                    and m["time_boot_ms"] == 3000]
        assert service.vehicle.authority().reason == "2 autopilots (1, 7): pin system_id"
        assert service.vehicle.vehicle_id == 1
        assert service.mode == "IDLE"
        assert any("standing down" in r.getMessage() and "2 autopilots (1, 7)" in r.getMessage()
                   for r in caplog.records)
        assert service.stats.rejected["foreign_system"] >= 2  # 7's frames are not used


async def test_with_a_pinned_system_id_a_second_autopilot_changes_nothing() -> None:
    async with on_bus(field_config(**{"mavlink.system_id": 1}), heartbeat=True) as (service, ap):
        uav = await ap.fly_decided(ap.uav_at(0), 2)
        ap.heartbeat(sysid=7)
        ap.position(2000, uav, sysid=7)
        await ap.fly_decided(uav, 2, start_ms=2000)
        assert CONFLICT not in ap.texts()
        assert service.vehicle.authority().may_command


async def test_udpin_companion_learns_the_next_autopilots_identity_from_its_stream(
        caplog: pytest.LogCaptureFixture) -> None:
    link = await open_link("udpin:127.0.0.1:0", 1, 191)
    assert isinstance(link, UdpLink)
    link.relock_after_s = 0.6
    service = mavlink_service(field_config(), link)
    task = asyncio.create_task(service.run())
    url = f"udpout:127.0.0.1:{link.local_address[1]}"
    first = FakeAutopilot(await open_link(url, 42, 1))
    second = FakeAutopilot(await open_link(url, 1, 1))
    try:
        with caplog.at_level(logging.INFO, logger="companion.mavlink"):
            first.heartbeat()
            await first.expect(named("COMMAND_LONG"))  # a provisional peer: stream requests
            await asyncio.sleep(0.6)  # heard for min_age_s before its positions lock it
            first.heartbeat()
            uav = await first.fly_decided(first.uav_at(0), 2)
            assert service.vehicle.vehicle_id == 42
            await asyncio.sleep(0.8)  # the first autopilot falls silent
            second.heartbeat()
            await second.expect(named("COMMAND_LONG", target_system=1))
            assert service.vehicle.vehicle_id == 1  # learned again, from its own heartbeat
            await asyncio.sleep(0.6)
            second.heartbeat()
            await second.fly_decided(uav, 2, start_ms=3000)
        hb = await second.expect(named("HEARTBEAT"), WAIT)
        assert hb.src_system == 1  # the companion speaks as its new vehicle
        texts = [r.getMessage() for r in caplog.records]
        assert any("vehicle identity changed: system 42 -> system 1" in t for t in texts)
        assert any("locked onto" in t and "system 1" in t for t in texts)
        assert link.relocks == 1
    finally:
        service.stop()
        await asyncio.wait_for(task, WAIT)
        for ap in (first, second):
            await ap.link.close()
        await link.close()
