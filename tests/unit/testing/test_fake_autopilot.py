"""The fake autopilot: identities, wire fidelity over a MemoryLink, the fence, the acks."""

from __future__ import annotations

import math

from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.transports import VirtualBus
from companion.testing.fake_autopilot import FakeAutopilot, circling, named
from companion.testing.site import COMPANION_COMP, SYS
from companion.types import Zone


def test_frames_carry_each_sender_identity_and_the_link_keeps_its_own() -> None:
    ap = FakeAutopilot.on_wire()
    ap.heartbeat(mode=mc.PLANE_MODE_LOITER)
    ap.step(1000)
    ap.zone(1000, Zone(3, 100.0, 200.0, 80.0, 150.0), active=False)
    ap.heartbeat(sysid=99)
    msgs = [m for f in ap.take() for m in Codec(0, 0).decode(f)]
    ids = [(m.name, m.src_system, m.src_component) for m in msgs]
    assert ids == [("HEARTBEAT", SYS, 1), ("RADAR_TARGET_MEASUREMENT", SYS, 25),
                   ("GLOBAL_POSITION_INT", SYS, 1), ("NO_FLY_ZONE", SYS, 26),
                   ("HEARTBEAT", 99, 1)]
    assert msgs[0]["custom_mode"] == mc.PLANE_MODE_LOITER and msgs[3]["flags"] == 0
    uav = circling(1000)
    assert abs(msgs[1]["range"] - math.hypot(uav.north, uav.east)) < 1e-3  # float32
    assert ap.link.system_id == SYS and ap.take() == []


def test_frames_go_where_the_test_says() -> None:
    got: list[bytes] = []
    ap = FakeAutopilot.on_wire(got.append)
    ap.position(0)
    assert len(got) == 1 and ap.take() == got


async def test_commands_are_acknowledged_when_asked() -> None:
    bus = VirtualBus((SYS, COMPANION_COMP), (SYS, 1))
    ap = FakeAutopilot(bus.b, acks=True)
    bus.a.send("COMMAND_LONG", target_system=SYS, target_component=1,
               command=mc.MAV_CMD_SET_MESSAGE_INTERVAL, confirmation=0, param1=33.0,
               param2=1e5, param3=0.0, param4=0.0, param5=0.0, param6=0.0, param7=0.0)
    await ap.expect(named("COMMAND_LONG"))
    ack = await bus.a.recv()
    assert ack.name == "COMMAND_ACK" and ack["command"] == mc.MAV_CMD_SET_MESSAGE_INTERVAL
    assert (ack["target_system"], ack["target_component"]) == (SYS, COMPANION_COMP)
