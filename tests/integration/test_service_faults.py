"""The service on a VirtualBus under repeated, late and restarted autopilot timestamps,
duplicated radar and lost positions."""

from __future__ import annotations

import math

import pytest

from companion.mavlink import constants as mc
from companion.testing.fake_autopilot import attitude, fly, named, statustext
from companion.testing.harness import on_bus
from companion.testing.site import field_config
from companion.types import UAVState

pytestmark = pytest.mark.timeout(60)
UAV0 = UAVState(-200.0, -100.0, 20.0, math.pi / 2)


async def test_repeated_and_slightly_older_positions_never_decide_twice() -> None:
    async with on_bus(field_config(), heartbeat=True) as (service, ap):
        uav = UAV0
        ap.step(0, uav)
        await ap.expect(attitude(0))
        uav = fly(uav, 1.0)
        ap.step(1000, uav)
        ap.position(1000, uav)  # a repeat (duplicated datagram)
        ap.position(900, fly(UAV0, 0.9))  # slightly older (reordered)
        ap.position(1000, uav)
        await ap.expect(attitude(1000))
        await ap.drain(0.3)
        assert service.stats.decisions == 2
        assert service.stats.rejected["position_out_of_order"] == 3
        assert service.stats.clock_resets == 0
        ap.step(2000, fly(uav, 1.0))
        await ap.expect(attitude(2000))
        assert service.stats.decisions == 3


async def test_a_late_packet_far_behind_is_not_a_reboot() -> None:
    async with on_bus(field_config(), heartbeat=True) as (service, ap):
        uav = await ap.fly_decided(UAV0, 6)
        ap.position(1000, fly(UAV0, 1.0))  # 4 s stale: a very late datagram
        ap.position(2000, fly(UAV0, 2.0))  # and another
        ap.step(6000, uav)
        await ap.expect(attitude(6000))
        assert service.stats.clock_resets == 0
        assert service.stats.rejected["position_clock_back"] == 2
        rec = service.last_record
        assert rec is not None and rec.estimate is not None and rec.time == 6.0


async def test_autopilot_reboot_resets_the_track_and_the_decision_clock() -> None:
    async with on_bus(field_config(), heartbeat=True) as (service, ap):
        uav = await ap.fly_decided(UAV0, 8)
        ap.received.clear()
        # The autopilot reboots: time_boot_ms restarts near 0 (positions at 10 Hz).
        t0 = 120
        for i in range(4):
            ap.step(t0 + 100 * i, fly(uav, 0.1 * i), radar=i == 0)
        await ap.expect(statustext("FAULT autopilot clock restarted"))
        att = await ap.expect(named("SET_ATTITUDE_TARGET"))
        assert att["time_boot_ms"] == t0 + 200  # decided on the confirming position
        assert service.stats.clock_resets == 1
        assert service.stats.rejected["position_clock_back"] == 2  # the first two
        streams = [m for m in ap.received if m.name == "COMMAND_LONG"
                   and m["command"] == mc.MAV_CMD_SET_MESSAGE_INTERVAL]
        assert {int(m["param1"]) for m in streams} >= {33, 30, 74}  # asked for again
        # The track restarted from the radar stamped on the new clock, and decisions
        # go on at the new clock's instants.
        rec = service.last_record
        assert rec is not None and rec.estimate is not None
        assert rec.estimate.time == pytest.approx((t0 + 200) * 1e-3)
        uav = fly(uav, 1.0)
        ap.step(1000, uav)
        await ap.expect(attitude(1000))
        ap.step(2000, fly(uav, 1.0))
        await ap.expect(attitude(2000))
        assert service.stats.clock_resets == 1


async def test_duplicated_radar_is_fused_once() -> None:
    async with on_bus(field_config(), heartbeat=True) as (service, ap):
        uav = UAV0
        ap.radar(0, uav)
        ap.radar(0, uav)  # the link repeated it
        ap.position(0, uav)
        await ap.expect(attitude(0))
        uav = fly(uav, 1.0)
        ap.radar(1000, uav)
        ap.step(1000, uav)  # and this one again
        await ap.expect(attitude(1000))
        assert service.stats.radar_fused == 2
        assert service.stats.rejected["radar_duplicate"] == 2
        assert service.step.core.tracker.updates == 2


async def test_radar_whose_position_was_lost_uses_the_states_either_side() -> None:
    async with on_bus(field_config(), heartbeat=True) as (service, ap):
        uav = UAV0
        ap.step(0, uav)
        await ap.expect(attitude(0))
        ap.radar(1000, fly(uav, 1.0))  # its position never arrives
        ap.step(2000, fly(uav, 2.0))
        await ap.expect(attitude(2000))
        assert service.stats.radar_fused == 3
        assert not service.stats.rejected["radar_no_recent_state"]


async def test_a_lost_stream_request_is_made_again_by_the_watchdog() -> None:
    """The autopilot streams positions at its default 4 Hz (the SET_MESSAGE_INTERVAL was
    lost): once a whole window of autopilot time shows it short of the 10 Hz asked, the
    watchdog asks again; a position stream at 10 Hz is left alone."""
    async with on_bus(field_config(), heartbeat=True) as (service, ap):
        def asked_positions() -> int:
            return sum(1 for m in ap.received if m.name == "COMMAND_LONG"
                       and m["command"] == mc.MAV_CMD_SET_MESSAGE_INTERVAL
                       and int(m["param1"]) == mc.MSG_ID_GLOBAL_POSITION_INT)

        await ap.expect(named("COMMAND_LONG", command=mc.MAV_CMD_SET_MESSAGE_INTERVAL))
        await ap.drain(0.3)
        on_connect = asked_positions()
        uav = UAV0
        for t_ms in range(0, 6000, 250):  # 4 Hz for 6 s: short of the rate asked
            ap.position(t_ms, fly(uav, t_ms * 1e-3))
        await ap.drain(0.5)  # two watchdog ticks
        assert asked_positions() == on_connect + 1
        assert service.stats.stream_requests_repeated >= 1
        repeated = service.stats.stream_requests_repeated
        for t_ms in range(6000, 18000, 100):  # 10 Hz: the request took
            ap.position(t_ms, fly(uav, t_ms * 1e-3))
        await ap.drain(0.5)
        assert asked_positions() == on_connect + 1
        assert service.stats.stream_requests_repeated - repeated <= 3  # ATTITUDE, VFR_HUD, WIND
