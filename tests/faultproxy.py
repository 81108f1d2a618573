"""Fault injection for the companion <-> sim autopilot loop (test tooling, not shipped).

Two layers, shared by ``tests/test_faults.py`` and ``benchmarks/fault_matrix.py``:

* :class:`FaultProxy` — an asyncio UDP proxy on 127.0.0.1 between a client (the
  companion, ``udpout:127.0.0.1:<proxy port>``) and a server (the sim autopilot,
  ``udpin:127.0.0.1:<sim port>``). Each direction has its own :class:`Faults`: loss,
  duplication, reordering, jitter, blackout windows (all traffic or some message ids),
  a content filter and a rewriter, drawn from its own seeded RNG, with counters.
  Every client address gets its own upstream socket (like a NAT), so a restarted
  client reaches the server from a new source port, exactly as it would without the
  proxy. With ``record=True`` every datagram is kept (time, direction, session,
  message id, fate, bytes) for the tests to inspect.
* :class:`Rig` — starts the sim autopilot and the companion as real processes with
  the proxy between them, and the fault cases built on it (``run_network``,
  ``run_link_loss``, ``run_radar_silence``, ``run_companion_kill``,
  ``run_clock_restart``), each returning an :class:`Outcome` (the sim's run summary,
  the proxy's counters and record, the companion's decision logs).

One MAVLink frame per datagram is assumed (both ends of this project send so). The
record keeps each datagram as the proxy received it (before any rewrite).
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import json
import math
import os
import random
import socket
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import yaml

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # the benchmark imports this file by path
    sys.path.insert(0, str(ROOT))

from companion.mavlink import constants as mc  # noqa: E402 - after the path set-up

TO_SERVER = "to_server"  # companion -> autopilot
TO_CLIENT = "to_client"  # autopilot -> companion
DIRECTIONS = (TO_SERVER, TO_CLIENT)
LOCALHOST = "127.0.0.1"

# Message ids used below (common.xml and the private dialect).
HEARTBEAT = mc.MSG_ID_HEARTBEAT
STATUSTEXT = mc.MSG_ID_STATUSTEXT
GLOBAL_POSITION_INT = mc.MSG_ID_GLOBAL_POSITION_INT
ATTITUDE = mc.MSG_ID_ATTITUDE
SET_ATTITUDE_TARGET = mc.MSG_ID_SET_ATTITUDE_TARGET
COMMAND_INT = mc.MSG_ID_COMMAND_INT
FOLLOW_TARGET = mc.MSG_ID_FOLLOW_TARGET
RADAR_TARGET_MEASUREMENT = mc.MSG_ID_RADAR_TARGET_MEASUREMENT
NO_FLY_ZONE = mc.MSG_ID_NO_FLY_ZONE


def frame_msg_id(data: bytes) -> int:
    """Message id of the MAVLink frame at the start of ``data`` (-1 if none)."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return -1


# ----------------------------------------------------------------------------------
# The proxy
# ----------------------------------------------------------------------------------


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


# ----------------------------------------------------------------------------------
# Reading and rewriting frames (for filters, rewriters and the tests' checks)
# ----------------------------------------------------------------------------------


class Wire:
    """Decode and re-encode single-frame datagrams with the project's own codec."""

    def __init__(self, system_id: int = 1) -> None:
        from companion.mavlink.codec import Codec

        self._decoder = Codec(0, 0)
        self._encoders: dict[int, Any] = {}
        self._system_id = system_id
        self._codec_cls = Codec

    def decode(self, data: bytes) -> Any:
        """The :class:`~companion.mavlink.transports.base.Message` in ``data``, or None."""
        msgs = self._decoder.decode(data)
        return msgs[0] if msgs else None

    def encode(self, msg: Any, **changes: Any) -> bytes:
        """``msg`` with ``changes`` applied, re-encoded from its own system/component."""
        enc = self._encoders.get(msg.src_system)
        if enc is None:
            enc = self._encoders[msg.src_system] = self._codec_cls(msg.src_system, 1)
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

    def down(self, data: bytes) -> bytes | None:
        msg_id = frame_msg_id(data)
        if msg_id not in (GLOBAL_POSITION_INT, ATTITUDE, RADAR_TARGET_MEASUREMENT, NO_FLY_ZONE,
                          24, 242):  # 24 GPS_RAW_INT, 242 HOME_POSITION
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
        if not self.restarted or frame_msg_id(data) not in (SET_ATTITUDE_TARGET,
                                                              FOLLOW_TARGET, 251):
            return data  # 251 NAMED_VALUE_FLOAT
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
        if msg_id != RADAR_TARGET_MEASUREMENT:
            return False
        msg = w.decode(data)
        return msg is not None and start_s * 1e6 <= int(msg["time_usec"]) < end_s * 1e6
    return drop


# ----------------------------------------------------------------------------------
# Running the loop through the proxy
# ----------------------------------------------------------------------------------


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOCALHOST, 0))
        return int(s.getsockname()[1])


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


@dataclass(frozen=True, slots=True)
class Clock:
    """How the sim runs: lockstep (with its decision timeout) or real time at a speedup."""

    lockstep: bool = True
    decision_timeout_s: float = 5.0
    speedup: float = 5.0

    def args(self) -> list[str]:
        if self.lockstep:
            return ["--lockstep", "--decision-timeout", f"{self.decision_timeout_s:g}"]
        # Real time starts once the companion is heard, as lockstep does, so runs do
        # not differ by how fast the companion process happened to boot.
        return ["--speedup", f"{self.speedup:g}", "--wait-for-peer"]

    def companion_overrides(self) -> dict[str, Any]:
        """Real time at speedup X: the companion's wall-clock timings divided by X
        (link timeout 3 s, re-sends 10 Hz, hold 2.5 s of simulated time), so the run
        is a 1x flight played X times faster, the decision's compute time apart."""
        if self.lockstep:
            return {}
        x = self.speedup
        return {"mavlink.link_timeout_s": 3.0 / x, "setpoints.max_hold_s": 2.5 / x,
                "setpoints.bank_resend_hz": min(50.0, 10.0 * x)}

    def describe(self) -> str:
        return (f"lockstep (timeout {self.decision_timeout_s:g} s)" if self.lockstep
                else f"real time x{self.speedup:g}")


def scenario_file(directory: Path, name: str = "reference", duration_s: float | None = None
                  ) -> tuple[Path, Any]:
    """Write the bundled scenario ``name`` (optionally shortened) as YAML; (path, model)."""
    from sim_autopilot.scenario import load_scenario

    scenario = load_scenario(name)
    if duration_s is not None:
        scenario = scenario.model_copy(update={"duration_s": float(duration_s)})
    data = scenario.model_dump(mode="json", exclude_none=True)
    path = directory / f"{scenario.name}-{scenario.duration_s:g}s.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, load_scenario(str(path))


class Rig:
    """The sim autopilot and the companion as processes, with a :class:`FaultProxy`
    between them. Use as ``async with Rig(...) as rig:``; every process is killed on
    exit if still running."""

    def __init__(self, workdir: Path, *, scenario: str = "reference",
                 duration_s: float | None = None, seed: int = 1, clock: Clock = Clock(),
                 policy: str = "hierarchical", companion: dict[str, Any] | None = None,
                 to_server: Faults | None = None, to_client: Faults | None = None,
                 proxy_seed: int = 0, record: bool = True,
                 companion_args: Sequence[str] = ()) -> None:
        from companion.demo import scenario_overrides

        self.dir = workdir
        self.dir.mkdir(parents=True, exist_ok=True)
        self.scenario_path, self.scenario = scenario_file(self.dir, scenario, duration_s)
        self.seed = seed
        self.clock = clock
        self.sim_port = free_udp_port()
        self.proxy = FaultProxy((LOCALHOST, self.sim_port), to_server=to_server,
                                to_client=to_client, seed=proxy_seed, record=record)
        self.overrides = {**scenario_overrides(self.scenario), "guidance.policy": policy,
                          **clock.companion_overrides(), **(companion or {})}
        self.config_path = self.dir / "field.yaml"
        from companion.config import nested_overrides

        self.config_path.write_text(yaml.safe_dump(nested_overrides(self.overrides)))
        self.summary_path = self.dir / "summary.json"
        self.companion_args = list(companion_args)
        self.sim: asyncio.subprocess.Process | None = None
        self.companions: list[asyncio.subprocess.Process] = []
        self._logs: list[Any] = []
        self.t_start = 0.0

    async def __aenter__(self) -> Rig:
        await self.proxy.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def _spawn(self, args: list[str], log_name: str) -> asyncio.subprocess.Process:
        log = open(self.dir / log_name, "ab")  # noqa: SIM115 - closed in stop()
        self._logs.append(log)
        return await asyncio.create_subprocess_exec(
            sys.executable, *args, stdin=asyncio.subprocess.DEVNULL, stdout=log,
            stderr=asyncio.subprocess.STDOUT, env=child_env(), cwd=self.dir)

    async def start_sim(self) -> None:
        self.t_start = time.monotonic()
        self.sim = await self._spawn(
            ["-m", "sim_autopilot", "--mavlink", f"udpin:{LOCALHOST}:{self.sim_port}",
             "--scenario", str(self.scenario_path), "--seed", str(self.seed),
             "--summary", str(self.summary_path), *self.clock.args()], "sim.log")

    async def start_companion(self) -> asyncio.subprocess.Process:
        n = len(self.companions)
        proc = await self._spawn(
            ["-m", "companion", "--mavlink", f"udpout:{LOCALHOST}:{self.proxy.port}",
             "--config", str(self.config_path), "--log-dir", str(self.dir / f"logs{n}"),
             *self.companion_args],
            f"companion{n}.log")
        self.companions.append(proc)
        return proc

    async def start(self) -> None:
        await self.start_sim()
        await self.start_companion()

    def kill_companion(self) -> None:
        """SIGKILL the running companion (the newest one)."""
        proc = self.companions[-1]
        if proc.returncode is None:
            proc.kill()

    async def wait_sim(self, timeout: float) -> dict[str, Any]:
        """Wait for the sim to finish; its run summary."""
        assert self.sim is not None
        try:
            code = await asyncio.wait_for(self.sim.wait(), timeout)
        except asyncio.TimeoutError:
            raise AssertionError(f"sim did not finish within {timeout:g} s:\n"
                                 + self.log_tail("sim.log")) from None
        if code != 0:
            raise AssertionError(f"sim exited {code}:\n" + self.log_tail("sim.log"))
        return dict(json.loads(self.summary_path.read_text()))

    async def stop_companion(self, timeout: float = 15.0) -> int | None:
        """SIGTERM the newest companion; its exit code."""
        proc = self.companions[-1]
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.terminate()
            try:
                await asyncio.wait_for(proc.wait(), timeout)
            except asyncio.TimeoutError:
                proc.kill()
                await proc.wait()
        return proc.returncode

    async def stop(self) -> None:
        for proc in (*self.companions, self.sim):
            if proc is not None and proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
        await self.proxy.close()
        for f in self._logs:
            f.close()
        self._logs.clear()

    def log_tail(self, name: str, lines: int = 40) -> str:
        path = self.dir / name
        if not path.exists():
            return ""
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    def decisions(self, index: int = 0) -> list[dict[str, Any]]:
        """The decision log of companion ``index`` (0 = the first one started)."""
        runs = sorted((self.dir / f"logs{index}").glob("*/decisions.jsonl"))
        if not runs:
            return []
        return [json.loads(line) for line in runs[-1].read_text().splitlines() if line.strip()]

    # -- reading the proxy record ---------------------------------------------------

    def messages(self, direction: str, msg_id: int, *, session: int | None = None,
                 delivered: bool | None = True) -> list[tuple[float, Any]]:
        """(proxy time, decoded message) of the recorded datagrams."""
        wire = _wire()
        out = []
        for p in self.proxy.where(direction, msg_id, session, delivered):
            msg = wire.decode(p.data)
            if msg is not None:
                out.append((p.t, msg))
        return out

    def statustexts(self, *, session: int | None = None, delivered: bool | None = True
                    ) -> list[tuple[float, str]]:
        return [(t, str(m["text"])) for t, m in
                self.messages(TO_SERVER, STATUSTEXT, session=session, delivered=delivered)]

    def sim_clock(self) -> Callable[[float], float]:
        """Proxy time -> sim time (s), from the GLOBAL_POSITION_INT stream (any session)."""
        pts = [(p.t, int(_wire().decode(p.data)["time_boot_ms"]) * 1e-3)
               for p in self.proxy.where(TO_CLIENT, GLOBAL_POSITION_INT, delivered=None)]
        ts = [t for t, _ in pts]

        def at(t: float) -> float:
            i = bisect.bisect_right(ts, t)
            return pts[i - 1][1] if i > 0 else 0.0
        return at


_WIRE: Wire | None = None


def _wire() -> Wire:
    global _WIRE
    if _WIRE is None:
        _WIRE = Wire()
    return _WIRE


# ----------------------------------------------------------------------------------
# The fault cases
# ----------------------------------------------------------------------------------


@dataclass(slots=True)
class Outcome:
    """What one fault case produced."""

    name: str
    clock: Clock
    summary: dict[str, Any] | None
    completed: bool
    wall_s: float
    notes: list[str] = field(default_factory=list)
    proxy: dict[str, dict[str, Any]] = field(default_factory=dict)
    rig: Rig | None = None
    checks: dict[str, Any] = field(default_factory=dict)

    @property
    def nofly(self) -> int | None:
        return None if self.summary is None else int(self.summary["nofly_waypoints"])

    @property
    def error_m(self) -> float | None:
        if self.summary is None or self.summary.get("mean_distance_error_m") is None:
            return None
        return float(self.summary["mean_distance_error_m"])

    def decisions_missed(self, steps: int) -> int | None:
        """Lockstep: the sim's count; real time: decision instants without a fresh
        setpoint applied (steps - decisions_applied)."""
        if self.summary is None:
            return None
        if self.clock.lockstep:
            return int(self.summary["decisions_missed"])
        return max(0, steps - int(self.summary["decisions_applied"]))

    @property
    def rejected(self) -> int | None:
        if self.summary is None:
            return None
        return sum(int(v) for v in self.summary["commands_rejected"].values())


def both(faults: Faults) -> dict[str, Faults]:
    """The same faults (independent copies) in both directions."""
    return {d: replace(faults, blackouts=list(faults.blackouts)) for d in DIRECTIONS}


#: The network faults of the issue: 30 % loss, duplicates, reordering, 200 ms jitter.
NETWORK = Faults(loss=0.30, duplicate=0.10, reorder=0.10, jitter_s=0.200)
#: The clock the network faults are run on. Real time, because lockstep distorts
#: them: simulated time is held while a decision is awaited, so a position lost costs
#: a whole decision (a 10 Hz stream costs 0.1 s) and 200 ms of wall-clock jitter
#: delays a radar report or a speed command by several decision periods. At speedup
#: X the proxy's jitter and the companion's wall-clock timings are divided by X.
NETWORK_CLOCK = Clock(lockstep=False, speedup=5.0)
#: Lockstep decision timeout used when network faults are run in lockstep anyway: a
#: healthy round trip is at most 0.2 s (downlink jitter) + the decision + 0.2 s
#: (uplink), and the 10 Hz re-sends survive the loss of the first copies; 0.8 s leaves
#: two re-sends of margin. It changes only the wall time of the ~30 % of steps whose
#: position was lost (simulated time is held meanwhile).
NETWORK_TIMEOUT_S = 0.8


def _outcome(name: str, rig: Rig, summary: dict[str, Any] | None, t0: float) -> Outcome:
    return Outcome(name, rig.clock, summary, summary is not None, time.monotonic() - t0,
                   proxy={d: c.as_dict() for d, c in rig.proxy.counters.items()}, rig=rig)


def _budget(rig: Rig) -> float:
    """Wall seconds the sim may take (generously)."""
    sim_s = rig.scenario.duration_s
    c = rig.clock
    return 60 + (sim_s * (c.decision_timeout_s + 0.5) if c.lockstep else sim_s / c.speedup)


async def run_network(workdir: Path, faults: Faults | None, *, duration_s: float | None = None,
                      seed: int = 1, scenario: str = "reference", proxy_seed: int = 0,
                      clock: Clock = NETWORK_CLOCK,
                      name: str = "network", policy: str = "hierarchical") -> Outcome:
    """A whole run with ``faults`` in both directions (None: a clean run).

    In real time at speedup X the jitter and the reorder hold (times) are applied in
    simulated time, i.e. divided by X, as the companion's wall-clock timings are.
    """
    dirs: dict[str, Faults] = {}
    if faults is not None:
        scale = 1.0 if clock.lockstep else 1.0 / clock.speedup
        dirs = both(replace(faults, jitter_s=faults.jitter_s * scale,
                            reorder_hold_s=faults.reorder_hold_s * scale))
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed, clock=clock,
                   policy=policy, proxy_seed=proxy_seed, **dirs) as rig:
        await rig.start()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        return _outcome(name, rig, summary, t0)


async def _await(rig: Rig, pred: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}\n" + rig.log_tail("sim.log"))
        if rig.sim is not None and rig.sim.returncode is not None:
            raise AssertionError(f"sim ended while waiting for {what}")
        await asyncio.sleep(0.02)


def _sim_time_now(rig: Rig) -> float:
    pkts = rig.proxy.where(TO_CLIENT, GLOBAL_POSITION_INT, delivered=None)
    return int(_wire().decode(pkts[-1].data)["time_boot_ms"]) * 1e-3 if pkts else 0.0


async def _until_sim_time(rig: Rig, t_s: float) -> None:
    await _await(rig, lambda: _sim_time_now(rig) >= t_s, 60, f"sim time {t_s:g} s")


async def run_link_loss(workdir: Path, *, at_s: float = 15.0, blackout_s: float = 8.0,
                        clock: Clock = NETWORK_CLOCK, duration_s: float | None = 60.0,
                        seed: int = 1, scenario: str = "reference") -> Outcome:
    """Real time: both directions black out at sim time ``at_s`` for ``blackout_s``
    seconds of simulated time (no heartbeat for longer than the 3 s link timeout)."""
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock) as rig:
        await rig.start()
        await _until_sim_time(rig, at_s)
        wall = blackout_s / (1.0 if clock.lockstep else clock.speedup)
        window = rig.proxy.block("both", wall)
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome(f"autopilot link lost {blackout_s:g} s", rig, summary, t0)
        out.checks["blackout"] = (window.start_s, window.end_s)
        return out


async def run_radar_silence(workdir: Path, *, start_s: float = 15.0, end_s: float = 35.0,
                            duration_s: float | None = 50.0, seed: int = 1,
                            scenario: str = "reference", clock: Clock | None = None) -> Outcome:
    """Every radar measurement stamped in [start_s, end_s) of sim time is dropped
    (lockstep by default: the window is defined on the autopilot clock anyway)."""
    clock = clock or Clock(lockstep=True, decision_timeout_s=2.0)
    t0 = time.monotonic()
    down = Faults(drop=radar_silence(start_s, end_s))
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock, to_client=down) as rig:
        await rig.start()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome(f"radar silent {end_s - start_s:g} s", rig, summary, t0)
        out.checks["silence"] = (start_s, end_s)
        return out


async def run_companion_kill(workdir: Path, *, kill_at_s: float = 15.0,
                             dead_for_s: float = 6.0, clock: Clock = NETWORK_CLOCK,
                             duration_s: float | None = 60.0, seed: int = 1,
                             scenario: str = "reference") -> Outcome:
    """Real time: SIGKILL the companion at sim time ``kill_at_s``; ``dead_for_s`` sim
    seconds later start a new one with the same URL (so from a new source port)."""
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock) as rig:
        await rig.start()
        await _until_sim_time(rig, kill_at_s)
        rig.kill_companion()
        t_kill = rig.proxy.now()
        await rig.companions[0].wait()
        await asyncio.sleep(dead_for_s / (1.0 if clock.lockstep else clock.speedup))
        await rig.start_companion()
        t_restart = rig.proxy.now()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome("companion SIGKILL, restarted", rig, summary, t0)
        out.checks.update(t_kill=t_kill, t_restart=t_restart)
        return out


async def run_clock_restart(workdir: Path, *, at_s: float = 20.0,
                            duration_s: float | None = 50.0, seed: int = 1,
                            scenario: str = "reference", clock: Clock | None = None) -> Outcome:
    """The autopilot's clock restarts near 0 at sim time ``at_s`` (a reboot as the
    companion sees it; the proxy maps the companion's stamps back for the sim)."""
    clock = clock or Clock(lockstep=True, decision_timeout_s=1.0)
    restart = ClockRestart(at_s)
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock, to_client=Faults(rewrite=restart.down),
                   to_server=Faults(rewrite=restart.up)) as rig:
        await rig.start()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome("autopilot clock restart", rig, summary, t0)
        out.checks.update(at_s=at_s, offset_ms=restart.offset_ms)
        return out


def first(items: Sequence[tuple[float, Any]], pred: Callable[[Any], bool] = lambda m: True,
          after: float = -math.inf) -> tuple[float, Any] | None:
    """The first (t, msg) after ``after`` satisfying ``pred``."""
    for t, m in items:
        if t > after and pred(m):
            return t, m
    return None
