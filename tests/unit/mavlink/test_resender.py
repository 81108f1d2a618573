"""The MAVLink port's re-sender: the held bank goes again at the re-send rate, and a
GUIDED_CHANGE_SPEED without a COMMAND_ACK goes again with some of those re-sends."""

from __future__ import annotations

import asyncio
import contextlib
import time

from companion.config import FieldConfig
from companion.mavlink import constants as mc
from companion.mavlink.outbox import SPEED_RETRIES
from companion.mavlink.vehicle import MavlinkVehicle
from companion.stats import ServiceStats
from companion.testing.memory_link import MemoryLink
from companion.vehicle import Authority


def speed_commands(link: MemoryLink) -> int:
    return sum(1 for name, f in link.sent
               if name == "COMMAND_INT" and f["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED)


def attitudes(link: MemoryLink) -> int:
    return sum(1 for name, _ in link.sent if name == "SET_ATTITUDE_TARGET")


async def resend_for(vehicle: MavlinkVehicle, seconds: float) -> None:
    task = asyncio.create_task(vehicle._resender())
    await asyncio.sleep(seconds)
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


def commanding_vehicle() -> tuple[MavlinkVehicle, MemoryLink]:
    link = MemoryLink()
    vehicle = MavlinkVehicle(FieldConfig(), link, ServiceStats(), clock=time.monotonic)
    vehicle.authority = lambda: Authority(True)  # type: ignore[method-assign]
    return vehicle, link


async def test_an_unacknowledged_speed_is_sent_again_with_the_bank() -> None:
    vehicle, link = commanding_vehicle()
    vehicle.set_airspeed(19.0, 1.0)
    vehicle.set_bank(0.2, 1000)
    link.sent.clear()  # what the decision sent itself
    await resend_for(vehicle, 1.0)  # ~10 re-sends at 10 Hz
    assert attitudes(link) >= 6
    assert speed_commands(link) == SPEED_RETRIES
    assert vehicle.stats.speed_retries == SPEED_RETRIES
    assert vehicle.stats.resends == attitudes(link)


async def test_an_acknowledged_speed_is_not_sent_again() -> None:
    vehicle, link = commanding_vehicle()
    vehicle.set_airspeed(19.0, 1.0)
    vehicle.set_bank(0.2, 1000)
    vehicle.state.speed_acks += 1  # the COMMAND_ACK arrived
    link.sent.clear()
    await resend_for(vehicle, 0.6)
    assert attitudes(link) >= 3
    assert speed_commands(link) == 0


async def test_without_authority_nothing_is_re_sent() -> None:
    vehicle, link = commanding_vehicle()
    vehicle.set_airspeed(19.0, 1.0)
    vehicle.set_bank(0.2, 1000)
    vehicle.authority = lambda: Authority(False, "not armed")  # type: ignore[method-assign]
    link.sent.clear()
    await resend_for(vehicle, 0.4)
    assert link.sent == []
