"""A UDP fault proxy for the companion <-> sim autopilot loop.

:class:`FaultProxy` is an asyncio UDP proxy on 127.0.0.1 between a client (the
companion, ``udpout:127.0.0.1:<proxy port>``) and a server (the sim autopilot,
``udpin:127.0.0.1:<sim port>``). Each direction has its own :class:`Faults`: loss,
duplication, reordering, jitter, blackout windows (all traffic or some message ids), a
content filter and a rewriter, drawn from its own seeded RNG, with counters. Every
client address gets its own upstream socket (like a NAT), so a restarted client
reaches the server from a new source port, exactly as it would without the proxy.
With ``record=True`` every datagram is kept (time, direction, session, message id,
fate, bytes) for the tests to inspect. :class:`Wire`, :class:`ClockRestart` and
:func:`radar_silence` read and rewrite frames for the filters and rewriters;
:mod:`sim_autopilot.testing.rig` runs the whole loop through the proxy.

One MAVLink frame per datagram is assumed (both ends of this project send so). The
record keeps each datagram as the proxy received it (before any rewrite).
"""

from __future__ import annotations

import asyncio
import math
import random
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.message import Message
from companion.testing.wire_frames import frame_msg_id, message_id

__all__ = ["DIRECTIONS", "TO_CLIENT", "TO_SERVER", "Blackout", "ClockRestart", "Counters",
           "FaultProxy", "Faults", "Packet", "Wire", "radar_silence"]

TO_SERVER = "to_server"  # companion -> autopilot
TO_CLIENT = "to_client"  # autopilot -> companion
DIRECTIONS = (TO_SERVER, TO_CLIENT)
LOCALHOST = "127.0.0.1"


# -- the proxy ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Blackout:
    """Drop datagrams between ``start_s`` and ``end_s`` (proxy clock, s since start),
    all of them or only the message ids in ``msg_ids``."""

    start_s: float
    end_s: float
    msg_ids: frozenset[int] | None = None

    def covers(self, t: float, msg_id: int) -> bool:
        return self.start_s <= t < self.end_s and (self.msg_ids is None or msg_id in self.msg_ids)


@dataclass(slots=True)
class Faults:
    """What one direction suffers. Probabilities are per datagram and independent.

    ``loss``: dropped. ``duplicate``: sent twice (each copy with its own jitter).
    ``reorder``: held back and released just after the next datagram of the same
    session and direction (or after ``reorder_hold_s`` if none comes). ``jitter_s``:
    each copy delayed uniformly in [0, jitter_s] (which reorders too). ``blackouts``:
    windows of total or per-message-id silence. ``drop``: a content filter
    ``(msg_id, data) -> bool``. ``rewrite``: ``data -> data | None`` applied first
    (None drops). Filters and blackouts act before the random faults, which hit
    only the message ids in ``msg_ids`` when it is given.
    """

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    jitter_s: float = 0.0
    reorder_hold_s: float = 0.05
    blackouts: list[Blackout] = field(default_factory=list)
    drop: Callable[[int, bytes], bool] | None = None
    rewrite: Callable[[bytes], bytes | None] | None = None
    msg_ids: frozenset[int] | None = None

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability, not {p!r}")
        if self.jitter_s < 0 or self.reorder_hold_s < 0:
            raise ValueError("jitter_s and reorder_hold_s must be >= 0")

    @property
    def clean(self) -> bool:
        return not (self.loss or self.duplicate or self.reorder or self.jitter_s
                    or self.blackouts or self.drop or self.rewrite)


@dataclass(slots=True)
class Counters:
    """Per direction: datagrams received and what became of them."""

    received: int = 0
    delivered: int = 0  # copies handed to the socket (duplicates count twice)
    lost: int = 0
    blacked_out: int = 0
    filtered: int = 0  # the drop filter or the rewriter said no
    rewritten: int = 0
    duplicated: int = 0
    reordered: int = 0  # actually overtaken by a later datagram
    foreign: int = 0  # to_client only: datagrams from someone other than the server
    by_id: Counter[int] = field(default_factory=Counter)

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("received", "delivered", "lost", "blacked_out",
                                              "filtered", "rewritten", "duplicated",
                                              "reordered", "foreign")}


@dataclass(slots=True)
class Packet:
    """One datagram seen by the proxy (``record=True``)."""

    t: float  # proxy clock when it arrived
    direction: str
    session: int  # index of the client (0 = the first client, 1 = a restarted one, ...)
    msg_id: int
    data: bytes
    fate: str  # "delivered", "lost", "blackout", "filtered"
    copies: int = 0


class _Session:
    def __init__(self, index: int, client: tuple[str, int]) -> None:
        self.index = index
        self.client = client
        self.transport: asyncio.DatagramTransport | None = None
        self.waiting: list[bytes] = []
        self.held: dict[str, tuple[bytes, asyncio.TimerHandle, Callable[[float], None]]] = {}


class _Front(asyncio.DatagramProtocol):
    def __init__(self, proxy: FaultProxy) -> None:
        self.proxy = proxy

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.proxy._from_client(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:  # a dead client: ICMP refused
        pass


class _Upstream(asyncio.DatagramProtocol):
    def __init__(self, proxy: FaultProxy, session: _Session) -> None:
        self.proxy = proxy
        self.session = session

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.proxy._from_server(self.session, data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        pass


class FaultProxy:
    """UDP proxy with per-direction faults (see the module docstring).

    ``await proxy.start()`` binds ``127.0.0.1:<free port>`` (``proxy.port``); clients
    send there, the proxy forwards to ``server``. ``seed`` seeds one RNG per
    direction. :meth:`block` opens a blackout window now, for tests that react to
    what they see.
    """

    def __init__(self, server: tuple[str, int], *, to_server: Faults | None = None,
                 to_client: Faults | None = None, seed: int = 0, record: bool = False) -> None:
        self.server = server
        self.faults = {TO_SERVER: to_server or Faults(), TO_CLIENT: to_client or Faults()}
        self.counters = {d: Counters() for d in DIRECTIONS}
        self.record = record
        self.packets: list[Packet] = []
        self._rng = {d: random.Random(f"{seed}:{d}") for d in DIRECTIONS}
        self._sessions: dict[tuple[str, int], _Session] = {}
        self._front: asyncio.DatagramTransport | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._t0 = 0.0
        self.port = 0

    # -- life cycle -----------------------------------------------------------------

    async def start(self, port: int = 0) -> int:
        self._loop = asyncio.get_running_loop()
        transport, _ = await self._loop.create_datagram_endpoint(
            lambda: _Front(self), local_addr=(LOCALHOST, port))
        self._front = transport
        self.port = int(transport.get_extra_info("sockname")[1])
        self._t0 = self._loop.time()
        return self.port

    async def close(self) -> None:
        for s in self._sessions.values():
            for _, handle, _ in s.held.values():
                handle.cancel()
            if s.transport is not None:
                s.transport.close()
        if self._front is not None:
            self._front.close()

    async def __aenter__(self) -> FaultProxy:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def now(self) -> float:
        """Proxy clock: seconds since :meth:`start`."""
        assert self._loop is not None, "proxy not started"
        return self._loop.time() - self._t0

    @property
    def sessions(self) -> int:
        return len(self._sessions)

    def block(self, direction: str = "both", duration_s: float = math.inf,
              msg_ids: Iterable[int] | None = None) -> Blackout:
        """Black out ``direction`` ("both", TO_SERVER or TO_CLIENT) from now on."""
        t = self.now()
        window = Blackout(t, t + duration_s, None if msg_ids is None else frozenset(msg_ids))
        for d in (DIRECTIONS if direction == "both" else (direction,)):
            self.faults[d].blackouts.append(window)
        return window

    def unblock(self) -> None:
        """End every blackout window now."""
        t = self.now()
        for f in self.faults.values():
            f.blackouts = [Blackout(b.start_s, min(b.end_s, t), b.msg_ids) for b in f.blackouts]

    # -- forwarding -----------------------------------------------------------------

    def _from_client(self, data: bytes, addr: tuple[str, int]) -> None:
        session = self._sessions.get(addr)
        if session is None:
            session = _Session(len(self._sessions), addr)
            self._sessions[addr] = session
            assert self._loop is not None
            self._loop.create_task(self._open_upstream(session))
        if session.transport is None:
            session.waiting.append(data)
            return
        self._forward(TO_SERVER, session, data)

    async def _open_upstream(self, session: _Session) -> None:
        assert self._loop is not None
        transport, _ = await self._loop.create_datagram_endpoint(
            lambda: _Upstream(self, session), local_addr=(LOCALHOST, 0))
        session.transport = transport
        for data in session.waiting:
            self._forward(TO_SERVER, session, data)
        session.waiting.clear()

    def _from_server(self, session: _Session, data: bytes, addr: tuple[str, int]) -> None:
        if addr != self.server:
            self.counters[TO_CLIENT].foreign += 1
            return
        self._forward(TO_CLIENT, session, data)

    def _send_now(self, direction: str, session: _Session, data: bytes) -> None:
        try:
            if direction == TO_SERVER:
                assert session.transport is not None
                session.transport.sendto(data, self.server)
            else:
                assert self._front is not None
                self._front.sendto(data, session.client)
        except (OSError, AttributeError):  # closing
            return
        self.counters[direction].delivered += 1

    def _forward(self, direction: str, session: _Session, data: bytes) -> None:
        faults = self.faults[direction]
        count = self.counters[direction]
        rng = self._rng[direction]
        t = self.now()
        msg_id = frame_msg_id(data)
        count.received += 1
        count.by_id[msg_id] += 1
        packet = Packet(t, direction, session.index, msg_id, data, "delivered")
        if self.record:
            self.packets.append(packet)
        if any(b.covers(t, msg_id) for b in faults.blackouts):
            count.blacked_out += 1
            packet.fate = "blackout"
            return
        if faults.rewrite is not None:
            new = faults.rewrite(data)
            if new is None:
                count.filtered += 1
                packet.fate = "filtered"
                return
            if new != data:
                count.rewritten += 1
                data = new
        if faults.drop is not None and faults.drop(msg_id, data):
            count.filtered += 1
            packet.fate = "filtered"
            return
        # Random draws in a fixed order, whatever the outcome, so a seed gives one
        # pattern per datagram index.
        lose, dup, hold = rng.random(), rng.random(), rng.random()
        delays = [rng.uniform(0.0, faults.jitter_s), rng.uniform(0.0, faults.jitter_s)]
        if faults.msg_ids is not None and msg_id not in faults.msg_ids:
            self._deliver(direction, session, data, 0.0)
            return
        if lose < faults.loss:
            count.lost += 1
            packet.fate = "lost"
            return
        copies = 2 if dup < faults.duplicate else 1
        if copies == 2:
            count.duplicated += 1
        packet.copies = copies
        held = session.held.pop(direction, None)
        release_after = None
        if held is not None:  # this datagram overtakes the one held back
            held_data, handle, _ = held
            handle.cancel()
            count.reordered += 1
            release_after = held_data
        if hold < faults.reorder and release_after is None:
            self._hold(direction, session, data, copies, delays, faults.reorder_hold_s)
            return
        last = 0.0
        for i in range(copies):
            last = max(last, delays[i])
            self._deliver(direction, session, data, delays[i])
        if release_after is not None:
            self._deliver(direction, session, release_after, last + 1e-3)

    def _hold(self, direction: str, session: _Session, data: bytes, copies: int,
              delays: list[float], hold_s: float) -> None:
        assert self._loop is not None

        def flush(extra: float = 0.0) -> None:
            session.held.pop(direction, None)
            for i in range(copies):
                self._deliver(direction, session, data, delays[i] + extra)

        handle = self._loop.call_later(hold_s, flush)
        # When overtaken, only one copy goes out after the overtaker (simplest).
        session.held[direction] = (data, handle, flush)

    def _deliver(self, direction: str, session: _Session, data: bytes, delay: float) -> None:
        if delay <= 0.0:
            self._send_now(direction, session, data)
        else:
            assert self._loop is not None
            self._loop.call_later(delay, self._send_now, direction, session, data)

    # -- the record -----------------------------------------------------------------

    def where(self, direction: str | None = None, msg_id: int | None = None,
              session: int | None = None, delivered: bool | None = None) -> list[Packet]:
        """Recorded packets matching every criterion given."""
        return [p for p in self.packets
                if (direction is None or p.direction == direction)
                and (msg_id is None or p.msg_id == msg_id)
                and (session is None or p.session == session)
                and (delivered is None or (p.fate == "delivered") == delivered)]


# -- reading and rewriting frames (for filters, rewriters and the tests' checks) ---------


class Wire:
    """Decode and re-encode single-frame datagrams with the project's own codec."""

    def __init__(self) -> None:
        self._decoder = Codec(0, 0)
        self._encoders: dict[int, Codec] = {}

    def decode(self, data: bytes) -> Message | None:
        """The :class:`~companion.mavlink.transports.Message` in ``data``, or None."""
        msgs = self._decoder.decode(data)
        return msgs[0] if msgs else None

    def encode(self, msg: Message, **changes: Any) -> bytes:
        """``msg`` with ``changes`` applied, re-encoded from its own system/component."""
        enc = self._encoders.get(msg.src_system)
        if enc is None:
            enc = self._encoders[msg.src_system] = Codec(msg.src_system, 1)
        return bytes(enc.encode(msg.name, {**msg.fields, **changes},
                                component_id=msg.src_component))


class ClockRestart:
    """Rewriters that make the autopilot look rebooted at sim time ``at_s``.

    Downlink (``to_client``): every time field stamped at or after ``at_s`` on the
    sim's clock is moved back so that the clock restarts at ``restart_s`` (time_boot_ms
    "near 0"). Uplink (``to_server``): the companion's stamps on the restarted clock
    are moved forward again, so the sim still matches lockstep stamps and scores
    estimates against the right truth. A stamp that cannot be on the restarted clock
    (it would land beyond the sim's newest time) is left alone.
    """

    DOWN_MS: ClassVar[dict[str, str]] = {
        "GLOBAL_POSITION_INT": "time_boot_ms", "ATTITUDE": "time_boot_ms"}
    DOWN_US: ClassVar[dict[str, str]] = {
        "RADAR_TARGET_MEASUREMENT": "time_usec", "NO_FLY_ZONE": "time_usec",
        "GPS_RAW_INT": "time_usec", "HOME_POSITION": "time_usec"}
    UP_MS: ClassVar[dict[str, str]] = {
        "SET_ATTITUDE_TARGET": "time_boot_ms", "FOLLOW_TARGET": "timestamp",
        "NAMED_VALUE_FLOAT": "time_boot_ms"}

    def __init__(self, at_s: float, restart_s: float = 0.1) -> None:
        self.at_ms = round(at_s * 1000)
        self.offset_ms = self.at_ms - round(restart_s * 1000)
        self.newest_ms = 0
        self.restarted = False
        self.wire = Wire()
        self._down_ids = {message_id(n) for n in (*self.DOWN_MS, *self.DOWN_US)}
        self._up_ids = {message_id(n) for n in self.UP_MS}

    def down(self, data: bytes) -> bytes | None:
        msg_id = frame_msg_id(data)
        if msg_id not in self._down_ids:
            return data
        msg = self.wire.decode(data)
        if msg is None:
            return data
        if msg.name in self.DOWN_MS:
            key, scale = self.DOWN_MS[msg.name], 1
        else:
            key, scale = self.DOWN_US[msg.name], 1000
        stamp = int(msg[key])
        self.newest_ms = max(self.newest_ms, stamp // scale)
        if stamp < self.at_ms * scale:
            return data
        self.restarted = True
        return self.wire.encode(msg, **{key: stamp - self.offset_ms * scale})

    def up(self, data: bytes) -> bytes | None:
        if not self.restarted or frame_msg_id(data) not in self._up_ids:
            return data
        msg = self.wire.decode(data)
        if msg is None:
            return data
        key = self.UP_MS[msg.name]
        stamp = int(msg[key])
        if stamp + self.offset_ms > self.newest_ms + 1000:
            return data  # from before the restart
        return self.wire.encode(msg, **{key: stamp + self.offset_ms})


def radar_silence(start_s: float, end_s: float, wire: Wire | None = None
                  ) -> Callable[[int, bytes], bool]:
    """A drop filter: RADAR_TARGET_MEASUREMENT stamped in [start_s, end_s) sim time."""
    w = wire or Wire()

    def drop(msg_id: int, data: bytes) -> bool:
        if msg_id != mc.MSG_ID_RADAR_TARGET_MEASUREMENT:
            return False
        msg = w.decode(data)
        return msg is not None and start_s * 1e6 <= int(msg["time_usec"]) < end_s * 1e6
    return drop
