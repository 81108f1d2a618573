"""MAVLink 2 signing end to end, strangers on the UDP ports, and the key file.

In-process: the companion with ``mavlink.signing.require`` over the real Codec, fed
unsigned, wrongly signed, tampered and replayed frames next to the vehicle's signed
ones. Over real UDP on 127.0.0.1 (two processes, shortened scenario, lockstep):

* signing required both ways (``sim-autopilot --signing-key K --require-signing``,
  the companion's ``mavlink.signing.key_file`` / ``require``), the two joined through
  a MAVProxy-like relay that forwards every datagram to every other party, and a
  rogue on that relay (so its frames reach both processes from the address they
  trust) and on both processes' own ports. It sends unsigned and wrongly signed
  SET_ATTITUDE_TARGET / GUIDED_CHANGE_SPEED / DO_SET_MODE / RADAR_TARGET_MEASUREMENT
  and replays the signed frames it overhears. All of it is rejected and counted (the
  sim's summary ``link_rejected``; the companion's "link rejected" log), the run is
  exactly the in-process campaign's run of the same seed (nothing the rogue sent had
  any effect), and both processes warn that the key file is readable by others;
* without signing, a stranger's datagrams on either port are dropped
  (``foreign_peer``) and never redirect the replies (pymavlink's udpin would answer
  whoever sent last).
"""

from __future__ import annotations

import ast
import asyncio
import contextlib
import math
import os
import re
import signal
import sys
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from companion.config import load_config, nested_overrides
from companion.demo import free_udp_port, scenario_overrides
from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.messages import attitude_target_fields, quaternion_bank
from companion.mavlink.signing import SigningConfig
from companion.mavlink.tlog import read_tlog
from companion.testing import fake_autopilot, harness, wire_frames
from companion.testing.fake_autopilot import FakeAutopilot
from sim_autopilot.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
KEY = bytes(range(7, 39))
OTHER_KEY = bytes(range(100, 132))
SEED = 1
POLICY = "hierarchical"
STEPS = 25  # scenario seconds: a shortened reference run
pytestmark = pytest.mark.timeout(90)


def _vehicle(signing: SigningConfig | None) -> FakeAutopilot:
    """The vehicle's end, its frames kept (not sent) for the test to deliver."""
    return FakeAutopilot.on_wire(signing=signing)


def _heartbeat(v: FakeAutopilot, **kwargs: Any) -> bytes:
    v.heartbeat(**kwargs)
    (frame,) = v.take()
    return frame


def _step(v: FakeAutopilot, t_ms: int) -> list[bytes]:
    v.step(t_ms)
    return v.take()


# -- in-process: what the companion does with unsigned / wrong / replayed input ------------


async def test_companion_rejects_unsigned_wrong_replayed_and_tampered_input() -> None:
    signing = SigningConfig(KEY, require=True)
    h = harness.Harness(signing=signing)
    vehicle = _vehicle(signing)
    stranger = _vehicle(None)  # same ids, no key
    wrong = _vehicle(SigningConfig(OTHER_KEY, require=True))  # same ids, another key
    task = asyncio.create_task(h.service.run())
    try:
        # The real autopilot says LOITER; everyone else claims GUIDED and sends radar.
        h.link.feed(_heartbeat(vehicle, mode=mc.PLANE_MODE_LOITER))
        for d in _step(vehicle, 0):
            h.link.feed(d)
        await asyncio.sleep(0.1)
        for impostor in (stranger, wrong):
            h.link.feed(_heartbeat(impostor))
            for d in _step(impostor, 1000):
                h.link.feed(d)
        captured = _heartbeat(vehicle)  # a signed GUIDED heartbeat, delivered then replayed
        h.link.feed(captured)
        h.link.feed(captured)
        tampered = bytearray(_heartbeat(vehicle, mode=mc.PLANE_MODE_LOITER))
        tampered[10] = mc.PLANE_MODE_GUIDED  # custom_mode (payload byte 0) LOITER -> GUIDED
        h.link.feed(wire_frames.fix_crc(bytes(tampered)))
        rej = h.link.stats.rejected
        assert rej["unsigned"] == 3  # heartbeat, radar, position
        assert rej["bad_signature"] == 4  # the wrong key's three, and the tampered frame
        assert rej["replay"] == 1
        for d in _step(vehicle, 1000):
            h.link.feed(d)
        assert await h.decided(1000)  # the vehicle's own GUIDED heartbeat did arrive
        assert h.service.stats.radar_fused == 2  # the vehicle's radar only
        assert h.violations == []
        # A replayed radar measurement (captured, re-sent) is not fused twice.
        radar = _step(vehicle, 2000)[0]
        h.link.feed(radar)
        h.link.feed(radar)
        h.link.feed(_step(vehicle, 2000)[1])
        assert await h.decided(2000)
        assert rej["replay"] == 2 and h.service.stats.radar_fused == 3
    finally:
        h.service.stop()
        await asyncio.wait_for(task, 5)
    # Every frame the companion sent is signed with the key.
    checker = Codec(1, 1, SigningConfig(KEY, require=True))
    sent = [m for f in h.link.frames for m in checker.decode(f)]
    assert sent and all(m.signed for m in sent) and not checker.stats.rejected


async def test_signing_not_required_still_refuses_a_wrong_signature() -> None:
    h = harness.Harness(signing=SigningConfig(KEY, require=False))
    task = asyncio.create_task(h.service.run())
    try:
        h.link.feed(_heartbeat(_vehicle(None)))  # unsigned: accepted (not required)
        h.link.feed(_heartbeat(_vehicle(SigningConfig(OTHER_KEY, True))))
        await asyncio.sleep(0.05)
        assert h.link.stats.rejected == {"bad_signature": 1}
        assert h.service.vehicle.watch.ever_seen
    finally:
        h.service.stop()
        await asyncio.wait_for(task, 5)


# -- over real UDP ------------------------------------------------------------------------------


def _env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), e.get("PYTHONPATH")) if p)
    return e


class _Endpoint(asyncio.DatagramProtocol):
    """A UDP socket in the test: records what arrives, calls ``on_datagram``."""

    def __init__(self, on_datagram: Any = None) -> None:
        self.received: list[tuple[bytes, tuple[str, int]]] = []
        self.on_datagram = on_datagram
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.received.append((data, (addr[0], addr[1])))
        if self.on_datagram is not None:
            self.on_datagram(data, (addr[0], addr[1]))

    def sendto(self, data: bytes, addr: tuple[str, int]) -> None:
        assert self.transport is not None
        self.transport.sendto(data, addr)

    @property
    def port(self) -> int:
        assert self.transport is not None
        return int(self.transport.get_extra_info("sockname")[1])


async def _endpoint(on_datagram: Any = None) -> _Endpoint:
    loop = asyncio.get_running_loop()
    _, proto = await loop.create_datagram_endpoint(lambda: _Endpoint(on_datagram),
                                                   local_addr=("127.0.0.1", 0))
    return proto


class Relay:
    """MAVProxy / mavlink-router style: every datagram from a client goes to the sim and
    to every other client; every datagram from the sim goes to every client."""

    def __init__(self, sim_port: int) -> None:
        self.sim = ("127.0.0.1", sim_port)
        self.clients: list[tuple[str, int]] = []
        self.down: _Endpoint
        self.up: _Endpoint

    async def start(self) -> None:
        self.down = await _endpoint(self._from_client)
        self.up = await _endpoint(self._from_sim)

    def _from_client(self, data: bytes, addr: tuple[str, int]) -> None:
        if addr not in self.clients:
            self.clients.append(addr)
        self.up.sendto(data, self.sim)
        for c in self.clients:
            if c != addr:
                self.down.sendto(data, c)

    def _from_sim(self, data: bytes, addr: tuple[str, int]) -> None:
        for c in self.clients:
            self.down.sendto(data, c)

    def close(self) -> None:
        for e in (self.down, self.up):
            if e.transport is not None:
                e.transport.close()


class Rogue:
    """Sends forged, wrongly signed and replayed commands and measurements."""

    def __init__(self) -> None:
        self.plain = {c: Codec(1, c) for c in (1, 25, 191)}
        self.wrong = {c: Codec(1, c, SigningConfig(OTHER_KEY, True)) for c in (1, 25, 191)}
        self.sock: _Endpoint
        self.newest_ms = 0

    async def start(self) -> None:
        self.sock = await _endpoint()

    def forged(self) -> list[bytes]:
        """What a rogue would like the aircraft to do, as unsigned and wrong-key frames."""
        out = []
        for codecs in (self.plain, self.wrong):
            att = attitude_target_fields(1.2, self.newest_ms)  # 69 deg of bank
            out.append(codecs[191].encode("SET_ATTITUDE_TARGET",
                                          {"target_system": 1, "target_component": 1, **att}))
            out.append(codecs[191].encode("COMMAND_INT", {
                "target_system": 1, "target_component": 1, "frame": 0,
                "command": mc.MAV_CMD_GUIDED_CHANGE_SPEED, "current": 0, "autocontinue": 0,
                "param1": 0.0, "param2": 13.0, "param3": 3.0, "param4": 0.0, "x": 0, "y": 0,
                "z": 0.0}))
            out.append(codecs[191].encode("COMMAND_LONG", {
                "target_system": 1, "target_component": 1, "command": mc.MAV_CMD_DO_SET_MODE,
                "confirmation": 0, "param1": 1.0, "param2": float(mc.PLANE_MODE_LOITER),
                "param3": 0.0, "param4": 0.0, "param5": 0.0, "param6": 0.0, "param7": 0.0}))
            out.append(codecs[25].encode("RADAR_TARGET_MEASUREMENT", {
                "time_usec": self.newest_ms * 1000, "target_id": 0, "range": 5.0,
                "bearing": 0.0, "range_std": 0.1, "bearing_std": 0.01, "flags": 1}))
            loiter = fake_autopilot.heartbeat_fields(mode=mc.PLANE_MODE_LOITER)
            out.append(codecs[1].encode("HEARTBEAT", loiter))
        return out

    def overheard(self, ids: tuple[int, ...]) -> list[bytes]:
        """The latest signed frames heard of the given message ids (to replay them)."""
        latest: dict[int, bytes] = {}
        for data, _ in self.sock.received:
            if len(data) > 12 and data[0] == 0xFD and data[2] & 1:
                msg_id = data[7] | data[8] << 8 | data[9] << 16
                if msg_id in ids:
                    latest[msg_id] = data
                if msg_id == 33:  # GLOBAL_POSITION_INT: the autopilot's time now
                    self.newest_ms = int.from_bytes(data[10:14], "little")
        return list(latest.values())


async def _proc(*argv: str, log: Path, cwd: Path) -> asyncio.subprocess.Process:
    fh = open(log, "wb")  # noqa: SIM115 - closed by the child's exit
    try:
        return await asyncio.create_subprocess_exec(
            sys.executable, "-m", *argv, stdout=fh, stderr=fh, stdin=asyncio.subprocess.DEVNULL,
            env=_env(), cwd=cwd)
    finally:
        fh.close()


@contextlib.asynccontextmanager
async def _reaped(procs: list[asyncio.subprocess.Process]) -> AsyncIterator[None]:
    try:
        yield
    finally:
        for p in procs:
            if p.returncode is None:
                p.kill()
                await p.wait()


def _setup(tmp: Path, signing: dict[str, Any] | None) -> tuple[Path, Path, dict[str, Any]]:
    scenario = load_scenario("reference").model_copy(update={"duration_s": float(STEPS)})
    scn = tmp / "short.yaml"
    scn.write_text(yaml.safe_dump(scenario.model_dump()))
    overrides = {**scenario_overrides(scenario), "guidance.policy": POLICY}
    cfg = dict(overrides)
    if signing:
        cfg.update({f"mavlink.signing.{k}": v for k, v in signing.items()})
    field = tmp / "field.yaml"
    field.write_text(yaml.safe_dump(nested_overrides(cfg)))
    return scn, field, overrides


def _in_process_metrics(overrides: dict[str, Any]) -> dict[str, Any]:
    from sim_autopilot.runs.inprocess import run_one

    scenario = load_scenario("reference").model_copy(update={"duration_s": float(STEPS)})
    config = load_config(None, overrides).guidance_config()
    return dict(run_one(scenario, POLICY, SEED, config).metrics)


def _assert_same_run(summary: dict[str, Any], ref: dict[str, Any]) -> None:
    """The MAVLink run is the in-process one: nothing else steered or fed the filter."""
    assert summary["mean_distance_error_m"] == pytest.approx(ref["mean_distance_error_m"],
                                                             rel=1e-6, abs=1e-6)
    assert summary["danger_waypoints"] == ref["danger_waypoints"]
    assert summary["nofly_waypoints"] == ref["nofly_waypoints"]
    assert summary["min_nofly_clearance_m"] == pytest.approx(ref["min_nofly_clearance_m"],
                                                             abs=1e-4)


def _companion_link_rejected(log_text: str) -> dict[str, int]:
    """The counters of the companion's final "link rejected {...}" log line."""
    match = re.findall(r"companion stopped: .* link rejected (\{.*\})", log_text)
    assert match, log_text[-3000:]
    return dict(ast.literal_eval(match[-1]))


def _sim_tlog_is_clean(path: Path) -> None:
    """No forged command in the sim's tlog (it logs what it accepted and what it sent)."""
    banks = []
    for _, msg in read_tlog(path):
        if msg.name == "SET_ATTITUDE_TARGET":
            banks.append(abs(math.degrees(quaternion_bank(msg["q"]))))
        elif msg.name == "COMMAND_LONG":
            assert msg["command"] != mc.MAV_CMD_DO_SET_MODE
        elif msg.name == "COMMAND_INT":
            assert msg["param2"] != 13.0
        elif msg.name == "RADAR_TARGET_MEASUREMENT":
            assert msg["range"] != 5.0
    assert banks and max(banks) <= 35.0 + 1e-3


@pytest.mark.sitl
async def test_signed_loop_with_a_rogue_on_the_bus(tmp_path: Path) -> None:
    key_file = tmp_path / "signing.key"
    key_file.write_text(KEY.hex() + "\n")
    os.chmod(key_file, 0o644)  # readable by others: both processes must warn
    scn, field, overrides = _setup(tmp_path, {"key_file": str(key_file), "require": True})
    sim_port = free_udp_port()
    rogue = Rogue()
    await rogue.start()
    relay = Relay(sim_port)
    await relay.start()
    summary_path = tmp_path / "summary.json"
    sim = await _proc(
        "sim_autopilot", "--mavlink", f"udpin:127.0.0.1:{sim_port}", "--scenario", str(scn),
        "--seed", str(SEED), "--summary", str(summary_path), "--lockstep",
        "--signing-key", str(key_file), "--require-signing", "--tlog", str(tmp_path / "sim.tlog"),
        "--decision-timeout", "5", "--connect-timeout", "40", "--settle-time", "0.5",
        log=tmp_path / "sim.log", cwd=tmp_path)
    procs = [sim]
    async with _reaped(procs):
        # Before the companion: forged frames straight at the sim must not make the rogue
        # its peer (only a validly signed frame can).
        await asyncio.sleep(1.0)
        for frame in rogue.forged():
            rogue.sock.sendto(frame, ("127.0.0.1", sim_port))
        companion = await _proc(
            "companion", "--mavlink", f"udpout:127.0.0.1:{relay.down.port}", "--config",
            str(field), "--log-dir", str(tmp_path / "logs"), log=tmp_path / "companion.log",
            cwd=tmp_path)
        procs.append(companion)
        # Join the relay (it forwards to whoever has spoken), then attack until the end.
        rogue.sock.sendto(_heartbeat(_vehicle(None)), ("127.0.0.1", relay.down.port))
        replayed = 0
        while sim.returncode is None:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(sim.wait(), 0.05)
            replays = rogue.overheard((82, 75, 76, 53000))  # attitude, commands, radar
            replayed += len(replays)
            for frame in (*rogue.forged(), *replays):
                rogue.sock.sendto(frame, ("127.0.0.1", relay.down.port))
            for frame in replays[:1]:  # and straight at both processes' own ports
                rogue.sock.sendto(frame, ("127.0.0.1", sim_port))
                for client in relay.clients:
                    if client[1] != rogue.sock.port:
                        rogue.sock.sendto(frame, client)
        assert sim.returncode == 0, (tmp_path / "sim.log").read_text()[-3000:]
        companion.send_signal(signal.SIGTERM)
        assert await asyncio.wait_for(companion.wait(), 20) == 0
    relay.close()
    sim_log = (tmp_path / "sim.log").read_text()
    comp_log = (tmp_path / "companion.log").read_text()
    summary = yaml.safe_load(summary_path.read_text())
    assert replayed > 0
    # The loop ran, signed, undisturbed.
    assert summary["decisions_applied"] == STEPS and summary["decisions_missed"] == 0
    assert summary["commands_rejected"] == {} and summary["guided_timeouts"] == 0
    assert summary["max_abs_bank_deg_applied"] <= 35.0 + 1e-4
    _assert_same_run(summary, _in_process_metrics(overrides))
    # The sim rejected and counted everything the rogue sent.
    sim_rej = summary["link_rejected"]
    for reason in ("unsigned", "bad_signature", "replay", "foreign_peer"):
        assert sim_rej.get(reason, 0) > 0, sim_rej
    _sim_tlog_is_clean(tmp_path / "sim.tlog")
    # So did the companion (its final log line), which also warned while it happened.
    comp_rej = _companion_link_rejected(comp_log)
    for reason in ("unsigned", "bad_signature", "replay", "foreign_peer"):
        assert comp_rej.get(reason, 0) > 0, comp_rej
    assert "(unsigned, wrongly signed, replayed or foreign-address MAVLink input)" in comp_log
    # The key file is readable by others: both said so.
    assert "readable by group/others" in sim_log
    assert "readable by group/others" in comp_log


@pytest.mark.sitl
async def test_strangers_on_either_port_cannot_redirect_replies(tmp_path: Path) -> None:
    """No signing: the udpin sim and the udpout companion each answer only their peer."""
    scn, field, overrides = _setup(tmp_path, None)
    sim_port = free_udp_port()
    stranger = await _endpoint()
    rogue = Rogue()  # only its forged() frames: no socket needed
    summary_path = tmp_path / "summary.json"
    sim = await _proc(
        "sim_autopilot", "--mavlink", f"udpin:127.0.0.1:{sim_port}", "--scenario", str(scn),
        "--seed", str(SEED), "--summary", str(summary_path), "--lockstep",
        "--decision-timeout", "5", "--connect-timeout", "40", "--settle-time", "0.5",
        log=tmp_path / "sim.log", cwd=tmp_path)
    procs = [sim]
    async with _reaped(procs):
        await asyncio.sleep(0.5)
        companion = await _proc(
            "companion", "--mavlink", f"udpout:127.0.0.1:{sim_port}", "--config", str(field),
            "--log-dir", str(tmp_path / "logs"), log=tmp_path / "companion.log", cwd=tmp_path)
        procs.append(companion)
        companion_port = None
        while sim.returncode is None:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(sim.wait(), 0.05)
            if companion_port is None:  # the sim logs the peer it locked onto
                found = re.findall(r"locked onto peer 127\.0\.0\.1:(\d+)",
                                   (tmp_path / "sim.log").read_text())
                companion_port = int(found[0]) if found else None
                continue
            for frame in rogue.forged()[:5]:  # the unsigned ones
                stranger.sendto(frame, ("127.0.0.1", sim_port))
                stranger.sendto(frame, ("127.0.0.1", companion_port))
        assert sim.returncode == 0, (tmp_path / "sim.log").read_text()[-3000:]
        companion.send_signal(signal.SIGTERM)
        assert await asyncio.wait_for(companion.wait(), 20) == 0
    assert stranger.transport is not None
    stranger.transport.close()
    assert companion_port is not None
    assert stranger.received == []  # neither process ever answered the stranger
    summary = yaml.safe_load(summary_path.read_text())
    assert summary["decisions_applied"] == STEPS and summary["decisions_missed"] == 0
    assert summary["commands_rejected"] == {}
    assert summary["link_rejected"].get("foreign_peer", 0) > 0
    comp_rej = _companion_link_rejected((tmp_path / "companion.log").read_text())
    assert comp_rej.get("foreign_peer", 0) > 0
    _assert_same_run(summary, _in_process_metrics(overrides))
