"""One fake ArduPlane for socket-free tests: the vehicle's end of a link.

:class:`FakeAutopilot` speaks as system 1's autopilot (component 1), radar (25) and
obstacle sensor (26), as the sim autopilot does: HEARTBEAT with mode and arming,
GLOBAL_POSITION_INT, RADAR_TARGET_MEASUREMENT, NO_FLY_ZONE, the fence over the mission
protocol and, with ``acks=True``, a COMMAND_ACK for every command it receives. Any
message can be sent from any identity (``comp=``, ``sysid=``) with any field
overridden. Over a :class:`~companion.mavlink.transports.VirtualBus` the fields pass as
given; over a :class:`~companion.testing.memory_link.MemoryLink` with a codec
(:meth:`FakeAutopilot.on_wire`) the real codec encodes them (float32, int ranges, CRC,
signing) and the frames go, as bytes, wherever the test says.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from companion.maths.angles import wrap_pi
from companion.mavlink import constants as mc
from companion.mavlink import messages as wire
from companion.mavlink.codec import Codec
from companion.mavlink.message import Message
from companion.mavlink.signing import SigningConfig
from companion.mavlink.transports import Link
from companion.testing.memory_link import MemoryLink
from companion.testing.site import ALT, COMPANION_COMP, FRAME, SYS
from companion.types import RadarMeasurement, UAVState, Zone

__all__ = ["WAIT", "FakeAutopilot", "attitude", "circling", "fly", "heartbeat_fields", "named",
           "statustext"]

#: Seconds any one expected message may take.
WAIT = 5.0
RADAR = mc.RADAR_COMPONENT_ID
SENSOR = mc.OBSTACLE_SENSOR_COMPONENT_ID
_COMMANDS = frozenset({"COMMAND_LONG", "COMMAND_INT"})


def heartbeat_fields(armed: bool = True, mode: int = mc.PLANE_MODE_GUIDED) -> dict[str, Any]:
    """An ArduPlane HEARTBEAT in ``mode`` (a PLANE_MODE_* number), armed or not."""
    base = mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mc.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return {"type": mc.MAV_TYPE_FIXED_WING, "autopilot": mc.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "base_mode": base, "custom_mode": mode, "system_status": mc.MAV_STATE_ACTIVE,
            "mavlink_version": 3}


def circling(t_ms: int, radius: float = 300.0, speed: float = 20.0) -> UAVState:
    """The UAV circling the origin at ``radius``: a tracking run's radar geometry, forever."""
    ang = speed * t_ms * 1e-3 / radius
    return UAVState(radius * math.cos(ang), radius * math.sin(ang), speed,
                    math.atan2(math.cos(ang), -math.sin(ang)))


def fly(uav: UAVState, dt: float) -> UAVState:
    """``uav`` after ``dt`` seconds of straight, level flight at its speed."""
    return UAVState(uav.north + uav.speed * dt * math.cos(uav.course),
                    uav.east + uav.speed * dt * math.sin(uav.course), uav.speed, uav.course)


class FakeAutopilot:
    """The vehicle's end of ``link``; ``path`` gives the UAV state at ``t_ms`` when a call
    does not, and radar measures ``target`` (north, east) from it."""

    def __init__(self, link: Link, *, path: Callable[[int], UAVState] = circling,
                 target: tuple[float, float] = (0.0, 0.0), acks: bool = False) -> None:
        self.link = link
        self.path = path
        self.target = target
        self.acks = acks
        self.received: list[Message] = []
        self._returned: dict[int, Message] = {}  # by id(); holding them keeps ids unique

    @classmethod
    def on_wire(cls, to: Callable[[bytes], object] | None = None, *,
                signing: SigningConfig | None = None, **kwargs: Any) -> FakeAutopilot:
        """A fake over a :class:`MemoryLink` that encodes as the autopilot (frames to
        ``to``, signed when ``signing``)."""
        return cls(MemoryLink(Codec(SYS, 1, signing), on_send=to), **kwargs)

    def take(self) -> list[bytes]:
        """The frames sent since the last call (over a :class:`MemoryLink`)."""
        assert isinstance(self.link, MemoryLink), "only a MemoryLink keeps frames"
        return self.link.take()

    # -- sending ------------------------------------------------------------------------

    def send(self, name: str, fields: Mapping[str, Any], *, comp: int = 1,
             sysid: int | None = None) -> None:
        """``name`` with ``fields`` from component ``comp`` of ``sysid`` (default ours)."""
        link = self.link
        own = link.system_id
        if sysid is not None and sysid != own:
            link.set_system_id(sysid)
        try:
            link.send_as(comp, name, **fields)
        finally:
            if link.system_id != own:
                link.set_system_id(own)

    def heartbeat(self, *, armed: bool = True, mode: int = mc.PLANE_MODE_GUIDED, comp: int = 1,
                  sysid: int | None = None, **over: Any) -> None:
        self.send("HEARTBEAT", {**heartbeat_fields(armed, mode), **over}, comp=comp,
                  sysid=sysid)

    def uav_at(self, t_ms: int) -> UAVState:
        return self.path(t_ms)

    def position(self, t_ms: int, uav: UAVState | None = None, *, comp: int = 1,
                 sysid: int | None = None, **over: Any) -> None:
        fields = wire.global_position_int(uav or self.uav_at(t_ms), FRAME, t_ms, ALT)
        self.send("GLOBAL_POSITION_INT", {**fields, **over}, comp=comp, sysid=sysid)

    def radar_fields(self, t_ms: int, uav: UAVState | None = None, **over: Any) -> dict[str, Any]:
        """RADAR_TARGET_MEASUREMENT of the target from ``uav`` (the path's) at ``t_ms``."""
        uav = uav or self.uav_at(t_ms)
        dn, de = self.target[0] - uav.north, self.target[1] - uav.east
        m = RadarMeasurement(t_ms * 1e-3, math.hypot(dn, de), wrap_pi(math.atan2(de, dn)))
        return {**wire.radar_target_measurement(m), **over}

    def radar(self, t_ms: int, uav: UAVState | None = None, *, comp: int = RADAR,
              sysid: int | None = None, **over: Any) -> None:
        self.send("RADAR_TARGET_MEASUREMENT", self.radar_fields(t_ms, uav, **over), comp=comp,
                  sysid=sysid)

    def zone(self, t_ms: int, zone: Zone, *, active: bool = True, comp: int = SENSOR,
             sysid: int | None = None, **over: Any) -> None:
        fields = {**wire.no_fly_zone(zone, FRAME, t_ms * 1e-3), "flags": int(active)}
        self.send("NO_FLY_ZONE", {**fields, **over}, comp=comp, sysid=sysid)

    def step(self, t_ms: int, uav: UAVState | None = None, *, radar: bool = True) -> None:
        """One lockstep step: the radar first (unless ``radar=False``), then the position."""
        if radar:
            self.radar(t_ms, uav)
        self.position(t_ms, uav)

    async def fly_decided(self, uav: UAVState, seconds: int, *, start_ms: int = 0,
                          timeout: float = WAIT) -> UAVState:
        """One step a second from ``start_ms`` on a straight line from ``uav``, each
        awaited until commanded (its SET_ATTITUDE_TARGET); the UAV after them."""
        for k in range(seconds):
            self.step(start_ms + k * 1000, uav)
            await self.expect(attitude(start_ms + k * 1000), timeout)
            uav = fly(uav, 1.0)
        return uav

    def fence_count(self, count: int) -> None:
        self.send("MISSION_COUNT", {"target_system": SYS, "target_component": COMPANION_COMP,
                                    "count": count, "mission_type": mc.MAV_MISSION_TYPE_FENCE})

    def fence_item(self, seq: int, **item: Any) -> None:
        """MISSION_ITEM_INT ``seq`` of the fence; ``item`` gives command, param1, x, y..."""
        self.send("MISSION_ITEM_INT", {
            "target_system": SYS, "target_component": COMPANION_COMP, "seq": seq,
            "frame": mc.MAV_FRAME_GLOBAL, "current": 0, "autocontinue": 0, "param1": 0.0,
            "param2": 0.0, "param3": 0.0, "param4": 0.0, "x": 0, "y": 0, "z": 0.0,
            "mission_type": mc.MAV_MISSION_TYPE_FENCE, **item})

    async def serve_fence(self, items: Iterable[Mapping[str, Any]],
                          timeout: float = WAIT) -> list[Message]:
        """Answer the companion's fence download with ``items``; the requests it sent
        (MISSION_REQUEST_LIST, one MISSION_REQUEST_INT per item) and its MISSION_ACK."""
        items = list(items)
        got = [await self.expect(named("MISSION_REQUEST_LIST"), timeout)]
        self.fence_count(len(items))
        for _ in items:
            ask = await self.expect(named("MISSION_REQUEST_INT"), timeout)
            got.append(ask)
            self.fence_item(int(ask["seq"]), **items[int(ask["seq"]) % len(items)])
        got.append(await self.expect(named("MISSION_ACK"), timeout))
        return got

    # -- receiving ----------------------------------------------------------------------

    def _note(self, msg: Message) -> None:
        self.received.append(msg)
        if self.acks and msg.name in _COMMANDS:
            self.send("COMMAND_ACK", {"command": msg["command"], "result": mc.MAV_RESULT_ACCEPTED,
                                      "progress": 0, "result_param2": 0,
                                      "target_system": msg.src_system,
                                      "target_component": msg.src_component})

    async def expect(self, pred: Callable[[Message], bool], timeout: float = WAIT) -> Message:
        """The first message satisfying ``pred`` not yet returned by ``expect``: one
        already received, else the next to arrive (all are kept in ``received``)."""
        for msg in self.received:
            if id(msg) not in self._returned and pred(msg):
                self._returned[id(msg)] = msg
                return msg

        async def wait() -> Message:
            while True:
                msg = await self.link.recv()
                self._note(msg)
                if pred(msg):
                    self._returned[id(msg)] = msg
                    return msg
        return await asyncio.wait_for(wait(), timeout)

    async def drain(self, duration: float) -> list[Message]:
        """Everything arriving within ``duration`` seconds."""
        return [m for _, m in await self.drain_timed(duration)]

    async def drain_timed(self, duration: float) -> list[tuple[float, Message]]:
        """Like :meth:`drain`, with each message's arrival time (event-loop clock)."""
        loop = asyncio.get_running_loop()
        out: list[tuple[float, Message]] = []
        with contextlib.suppress(asyncio.TimeoutError):
            async with asyncio.timeout(duration):
                while True:
                    msg = await self.link.recv()
                    self._note(msg)
                    out.append((loop.time(), msg))
        return out

    def texts(self) -> list[str]:
        """The STATUSTEXTs received so far."""
        return [str(m["text"]) for m in self.received if m.name == "STATUSTEXT"]


def named(name: str, **want: Any) -> Callable[[Message], bool]:
    """A predicate: message ``name`` with the fields ``want``."""
    return lambda m: m.name == name and all(m.get(k) == v for k, v in want.items())


def attitude(t_ms: int) -> Callable[[Message], bool]:
    """A predicate: the SET_ATTITUDE_TARGET of decision instant ``t_ms``."""
    return named("SET_ATTITUDE_TARGET", time_boot_ms=t_ms)


def statustext(prefix: str) -> Callable[[Message], bool]:
    """A predicate: a STATUSTEXT starting with ``prefix``."""
    return lambda m: m.name == "STATUSTEXT" and str(m["text"]).startswith(prefix)
