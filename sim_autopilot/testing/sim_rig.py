"""The sim autopilot's endpoint without sockets: world, mode machine and endpoint on one
end of a :class:`~companion.mavlink.transports.VirtualBus`, a ground station on the other."""

from __future__ import annotations

from typing import Any

from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.message import Message
from companion.mavlink.transports import Link, VirtualBus
from sim_autopilot.mavlink.endpoint import SimEndpoint
from sim_autopilot.world.airframe import mode_machine_for
from sim_autopilot.world.scenario import Scenario
from sim_autopilot.world.world import World

__all__ = ["GCS", "SimRig"]

#: The ground station's (system, component).
GCS = (255, 190)


class SimRig:
    """World + modes + endpoint (fence served) of system ``sysid``; the test is the GCS.
    Every message the sim sends is checked to be wire-valid (it must encode)."""

    def __init__(self, scenario: Scenario, *, seed: int = 1, sysid: int = 1) -> None:
        self.sysid = sysid
        self.world = World(scenario, seed=seed)
        self.modes = mode_machine_for(self.world, scenario.uav.speed)
        bus = VirtualBus((sysid, mc.MAV_COMP_ID_AUTOPILOT1), GCS)
        self.sim: Link = bus.a
        self.gcs: Link = bus.b
        self.ep = SimEndpoint(self.sim, self.world, self.modes, fence=True)
        self._codec = Codec(9, 9)

    def tell(self, name: str, **fields: Any) -> None:
        """Deliver a message from the GCS straight to the endpoint."""
        self.ep.handle(Message(name, fields, src_system=GCS[0], src_component=GCS[1]))

    def command(self, cmd: int, *params: float, target: tuple[int, int] | None = None) -> None:
        """COMMAND_LONG ``cmd`` with params 1..7 (missing ones 0) to ``target``."""
        sysid, comp = target if target is not None else (self.sysid, 1)
        p = [*params, *[0.0] * (7 - len(params))]
        self.tell("COMMAND_LONG", target_system=sysid, target_component=comp, command=cmd,
                  confirmation=0, **{f"param{i + 1}": float(v) for i, v in enumerate(p)})

    def drain(self) -> list[Message]:
        """What the sim sent since the last call."""
        out = self.gcs.take_pending()  # type: ignore[attr-defined]
        for msg in out:
            self._codec.roundtrip(msg.name, msg.fields)  # raises if not encodable
        return list(out)

    def run_streams(self, seconds: float) -> list[Message]:
        """Advance the world ``seconds``, polling the streams at the physics rate."""
        for _ in range(round(seconds / self.world.physics_dt)):
            self.ep.poll_streams()
            self.world.advance(self.world.physics_dt)
        return self.drain()
