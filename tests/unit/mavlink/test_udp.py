"""Transports: UDP peer locking, udpout filtering, TCP, tlogs, URL errors (127.0.0.1 only).

A ``udpin`` link without an identity book (the sim autopilot's) locks onto the first
sender of a valid frame; the companion's has one (companion/mavlink/identity.py): a
stranger that speaks first gets nothing, a provisional peer only heartbeats and stream
requests, and the locked peer's held frames arrive in order once its positions confirm it.
"""

from __future__ import annotations

import asyncio
import logging
import socket
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest

from companion.errors import ConfigError, LinkError
from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.identity import IdentityBook, Rules
from companion.mavlink.message import Message
from companion.mavlink.signing import SigningConfig
from companion.mavlink.tlog import read_tlog
from companion.mavlink.transports import TRANSPORTS, MavlinkLink, UdpLink, open_link, parse_url
from companion.mavlink.transports.base import Link

HB: dict[str, Any] = {"type": 1, "autopilot": 3, "base_mode": 129, "custom_mode": 15,
                      "system_status": 4, "mavlink_version": 3}
KEY = bytes(range(1, 33))
TIMEOUT = 5.0


async def recv(link: Link, timeout: float = TIMEOUT) -> Message:
    return await asyncio.wait_for(link.recv(), timeout)


def port_of(link: Link) -> int:
    assert isinstance(link, MavlinkLink)
    return int(link.local_address[1])  # type: ignore[attr-defined]


@pytest.fixture
async def closing() -> AsyncIterator[list[Link]]:
    links: list[Link] = []
    yield links
    for link in links:
        await link.close()


def stranger_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


async def nothing_arrives(sock: socket.socket, wait: float = 0.3) -> bool:
    await asyncio.sleep(wait)
    try:
        sock.recv(2048)
    except BlockingIOError:
        return True
    return False


async def test_udpin_udpout_exchange(closing: list[Link]) -> None:
    server = await open_link("udpin:127.0.0.1:0", 255, 190)
    closing.append(server)
    client = await open_link(f"udpout:127.0.0.1:{port_of(server)}", 1, 1)
    closing.append(client)
    client.send("HEARTBEAT", **HB)
    msg = await recv(server)
    assert msg.name == "HEARTBEAT" and msg.src_system == 1 and msg["custom_mode"] == 15
    server.send("PARAM_REQUEST_LIST", target_system=1, target_component=1)
    reply = await recv(client)
    assert reply.name == "PARAM_REQUEST_LIST" and reply.src_component == 190
    assert server.stats.received == 1 and client.stats.sent == 1


async def test_udpin_locks_onto_first_peer_and_ignores_stranger(closing: list[Link]) -> None:
    server = await open_link("udpin:127.0.0.1:0", 255, 190)
    closing.append(server)
    port = port_of(server)
    client = await open_link(f"udpout:127.0.0.1:{port}", 1, 1)
    closing.append(client)
    client.send("HEARTBEAT", **HB)
    await recv(server)

    stranger = stranger_socket()
    try:
        stranger.sendto(Codec(66, 1).encode("HEARTBEAT", HB), ("127.0.0.1", port))
        await asyncio.sleep(0.2)
        assert server.stats.rejected["foreign_peer"] == 1
        server.send("HEARTBEAT", **HB)  # must go to the locked peer, not the stranger
        assert (await recv(client)).src_system == 255
        assert await nothing_arrives(stranger)
        assert server.stats.received == 1
    finally:
        stranger.close()


async def test_signed_udpin_locks_only_on_a_signed_peer(closing: list[Link]) -> None:
    signing = SigningConfig(KEY, require=True)
    server = await open_link("udpin:127.0.0.1:0", 255, 190, signing=signing)
    closing.append(server)
    port = port_of(server)
    stranger = stranger_socket()
    try:
        stranger.sendto(Codec(66, 1).encode("HEARTBEAT", HB), ("127.0.0.1", port))
        await asyncio.sleep(0.2)
        assert server.stats.rejected["unsigned"] == 1
        client = await open_link(f"udpout:127.0.0.1:{port}", 1, 1, signing=signing)
        closing.append(client)
        client.send("HEARTBEAT", **HB)
        assert (await recv(server)).signed
        server.send("HEARTBEAT", **HB)
        assert (await recv(client)).signed
        assert await nothing_arrives(stranger)
    finally:
        stranger.close()


async def test_udpout_accepts_only_its_peer(closing: list[Link]) -> None:
    target = stranger_socket()  # plays the remote end
    try:
        client = await open_link(f"udpout:127.0.0.1:{target.getsockname()[1]}", 1, 1)
        closing.append(client)
        client.send("HEARTBEAT", **HB)
        await asyncio.sleep(0.1)
        _, client_addr = target.recvfrom(2048)
        other = stranger_socket()
        try:
            other.sendto(Codec(66, 1).encode("HEARTBEAT", HB), client_addr)
            target.sendto(Codec(2, 1).encode("HEARTBEAT", HB), client_addr)
            msg = await recv(client)
            assert msg.src_system == 2
            assert client.stats.rejected["foreign_peer"] == 1
        finally:
            other.close()
    finally:
        target.close()


async def test_send_before_any_peer_is_dropped(closing: list[Link]) -> None:
    server = await open_link("udpin:127.0.0.1:0", 255, 190)
    closing.append(server)
    server.send("HEARTBEAT", **HB)  # nobody to send to: dropped, never blocks
    assert server.stats.sent == 0
    assert isinstance(server, MavlinkLink) and server.unsent == 1


async def test_tlog_written_and_readable(tmp_path: Path, closing: list[Link]) -> None:
    tlog = tmp_path / "logs" / "flight.tlog"
    server = await open_link("udpin:127.0.0.1:0", 255, 190, tlog_path=tlog)
    closing.append(server)
    client = await open_link(f"udpout:127.0.0.1:{port_of(server)}", 1, 1)
    closing.append(client)
    client.send("HEARTBEAT", **HB)
    await recv(server)
    server.send("STATUSTEXT", severity=6, text="hello")
    await recv(client)
    records = list(read_tlog(tlog))  # flushed after each write: readable while open
    assert [m.name for _, m in records] == ["HEARTBEAT", "STATUSTEXT"]
    assert records[0][0] <= records[1][0]
    assert records[1][1]["text"] == "hello"

    from pymavlink import mavutil  # only tests may import pymavlink besides the adapter

    mlog = mavutil.mavlink_connection(str(tlog))
    first = mlog.recv_match(type="HEARTBEAT", blocking=False)
    assert first is not None and first.custom_mode == 15
    assert abs(first._timestamp - records[0][0]) < 1e-3


async def test_unwritable_tlog_warns_once_and_link_works(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, closing: list[Link]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with caplog.at_level(logging.WARNING):
        server = await open_link("udpin:127.0.0.1:0", 255, 190, tlog_path=blocker / "a.tlog")
    closing.append(server)
    client = await open_link(f"udpout:127.0.0.1:{port_of(server)}", 1, 1)
    closing.append(client)
    client.send("HEARTBEAT", **HB)
    assert (await recv(server)).name == "HEARTBEAT"
    assert sum("tlog" in r.getMessage() for r in caplog.records) == 1


async def test_tcpin_and_tcp_stream(closing: list[Link]) -> None:
    server = await open_link("tcpin:127.0.0.1:0", 255, 190)
    closing.append(server)
    client = await open_link(f"tcp:127.0.0.1:{port_of(server)}", 1, 1)
    closing.append(client)
    for i in range(20):
        client.send("NAMED_VALUE_FLOAT", time_boot_ms=i, name="dec_time", value=0.01 * i)
    got = [await recv(server) for _ in range(20)]
    assert [m["time_boot_ms"] for m in got] == list(range(20))
    assert got[3]["name"] == "dec_time"
    await asyncio.sleep(0.05)
    server.send("HEARTBEAT", **HB)
    assert (await recv(client)).src_system == 255


async def test_recv_after_close_raises(closing: list[Link]) -> None:
    link = await open_link("udpin:127.0.0.1:0", 255, 190)
    await link.close()
    with pytest.raises(LinkError):
        await recv(link)
    with pytest.raises(LinkError):
        link.send("HEARTBEAT", **HB)


@pytest.mark.parametrize(
    "url", ["", "udpin:127.0.0.1", "udpout:127.0.0.1:0", "tcp:host:notaport",
            "bogus:1.2.3.4:5", "udpin:127.0.0.1:70000", "/dev/ttyS0,fast"],
)
async def test_bad_url_is_config_error(url: str) -> None:
    with pytest.raises(ConfigError):
        await open_link(url, 1, 1)


async def test_unopenable_transports_are_link_errors() -> None:
    with pytest.raises(LinkError):
        await open_link("serial:/dev/does-not-exist-fisher:57600", 1, 1)
    with pytest.raises(LinkError):
        await open_link("udpin:203.0.113.1:0", 1, 1)  # not an address of this machine


def test_every_url_scheme_has_a_transport() -> None:
    for url in ("udpin:127.0.0.1:0", "udp:127.0.0.1:0", "udpout:127.0.0.1:1", "tcp:h:1",
                "tcpin:h:0", "/dev/ttyS0,57600", "COM3", "serial:/dev/ttyUSB0:921600",
                "virtual:bus"):
        assert parse_url(url).scheme in TRANSPORTS
    assert TRANSPORTS["udp"] is TRANSPORTS["udpin"] is UdpLink


async def test_virtual_url_pairs_two_links(closing: list[Link]) -> None:
    a = await open_link("virtual:pair-test", 1, 1, tlog_path="unused.tlog")
    b = await open_link("virtual:pair-test", 255, 190)
    closing.extend((a, b))
    a.send("HEARTBEAT", **HB)
    msg = await recv(b)
    assert (msg.name, msg.src_system, msg.src_component) == ("HEARTBEAT", 1, 1)
    b.set_system_id(7)
    b.send("HEARTBEAT", **HB)
    assert (await recv(a)).src_system == 7
    with pytest.raises(ConfigError):
        await open_link("virtual:signed", 1, 1, signing=SigningConfig(KEY, require=True))


async def test_set_system_id_changes_the_sender(closing: list[Link]) -> None:
    server = await open_link("udpin:127.0.0.1:0", 255, 190)
    client = await open_link(f"udpout:127.0.0.1:{port_of(server)}", 1, 1)
    closing.extend((server, client))
    client.set_system_id(42)
    client.send("HEARTBEAT", **HB)
    assert (await recv(server)).src_system == 42
    with pytest.raises(ConfigError):
        client.set_system_id(256)


# -- the companion's udpin: an identity book picks the peer ------------------------------

POSITION: dict[str, Any] = {"time_boot_ms": 1000, "lat": 473977420, "lon": 85455940,
                            "alt": 608000, "relative_alt": 120000, "vx": 2000, "vy": 0,
                            "vz": 0, "hdg": 9000}


async def _identified(closing: list[Link], signing: SigningConfig | None = None) -> UdpLink:
    server = await open_link("udpin:127.0.0.1:0", 1, 191, signing=signing)
    assert isinstance(server, UdpLink)
    closing.append(server)
    server.use_identity(IdentityBook(rules=Rules(min_age_s=0.2)))
    return server


async def test_identified_udpin_a_stranger_first_gets_nothing_the_autopilot_locks(
        closing: list[Link]) -> None:
    server = await _identified(closing)
    addr = ("127.0.0.1", port_of(server))
    stranger = stranger_socket()
    try:
        stranger.sendto(Codec(42, 1).encode("HEARTBEAT", HB), addr)  # clean, and first
        for i in range(8):  # then garbage and garbled frames
            stranger.sendto(bytes(range(i, i + 40)), addr)
            stranger.sendto(Codec(42, 1).encode("HEARTBEAT", HB)[:-3] + b"\0\0\0", addr)
        await asyncio.sleep(0.2)
        assert server.current_identity().system is None
        server.send("HEARTBEAT", **HB)
        assert server.unsent == 1  # nobody to send to
        client = await open_link(f"udpout:127.0.0.1:{addr[1]}", 1, 1)
        closing.append(client)
        client.send("HEARTBEAT", **HB)
        await asyncio.sleep(0.1)
        ident = server.current_identity()
        assert (ident.system, ident.confirmed, ident.trusted) == (1, False, False)
        server.send("STATUSTEXT", severity=6, text="not yet")  # only heartbeats and
        server.send("COMMAND_LONG", target_system=1, target_component=1,  # stream requests
                    command=mc.MAV_CMD_SET_MESSAGE_INTERVAL, confirmation=0, param1=33.0,
                    param2=1e5, param3=0.0, param4=0.0, param5=0.0, param6=0.0, param7=0.0)
        assert server.withheld == 1
        assert (await recv(client)).name == "COMMAND_LONG"
        with pytest.raises(asyncio.TimeoutError):  # the provisional peer's frames wait
            await recv(server, timeout=0.1)
        await asyncio.sleep(0.15)
        client.send("GLOBAL_POSITION_INT", **POSITION)
        got = [await recv(server), await recv(server)]
        assert [m.name for m in got] == ["HEARTBEAT", "GLOBAL_POSITION_INT"]
        assert server.current_identity().confirmed
        server.send("STATUSTEXT", severity=6, text="locked")
        assert (await recv(client)).name == "STATUSTEXT"
        stranger.sendto(Codec(42, 1).encode("HEARTBEAT", HB), addr)
        await asyncio.sleep(0.1)
        assert server.stats.rejected["foreign_peer"] == 1  # dropped unread
        assert server.stats.rejected["peer_mostly_unparsed"] >= 1
        assert await nothing_arrives(stranger)
        report = {r["peer"]: r for r in server.identity.report()}  # type: ignore[union-attr]
        assert report[f"127.0.0.1:{stranger.getsockname()[1]}"]["refused"]["peer_locked"] == 1
    finally:
        stranger.close()


async def test_identified_udpin_an_unsigned_first_talker_cannot_lock(
        closing: list[Link]) -> None:
    signing = SigningConfig(KEY, require=True)
    server = await _identified(closing, signing)
    addr = ("127.0.0.1", port_of(server))
    stranger = stranger_socket()
    try:
        for _ in range(3):
            stranger.sendto(Codec(1, 1).encode("HEARTBEAT", HB), addr)
            stranger.sendto(Codec(1, 1).encode("GLOBAL_POSITION_INT", POSITION), addr)
        await asyncio.sleep(0.3)
        assert server.current_identity().system is None
        assert server.stats.rejected["unsigned"] == 6
        client = await open_link(f"udpout:127.0.0.1:{addr[1]}", 1, 1, signing=signing)
        closing.append(client)
        client.send("HEARTBEAT", **HB)
        await asyncio.sleep(0.25)
        client.send("GLOBAL_POSITION_INT", **POSITION)
        assert (await recv(server)).signed
        ident = server.current_identity()
        assert isinstance(client, UdpLink) and isinstance(ident.address, tuple)
        assert ident.confirmed and ident.address[1] == client.local_address[1]
        assert await nothing_arrives(stranger)
    finally:
        stranger.close()


async def test_identified_udpin_messages_outside_the_dialect_are_not_garbage(
        closing: list[Link]) -> None:
    """ArduPlane streams ardupilotmega messages the companion's dialect lacks: well
    formed, so they do not make its stream look unparseable."""
    server = await _identified(closing)
    client = await open_link(f"udpout:127.0.0.1:{port_of(server)}", 1, 1)
    closing.append(client)
    assert isinstance(client, UdpLink)
    unknown = client.codec.raw_frame(60000, bytes(20), src_system=1, src_component=1,
                                     crc_extra=7)
    client.send("HEARTBEAT", **HB)
    for _ in range(20):
        client._write(unknown)
    await asyncio.sleep(0.25)
    client.send("GLOBAL_POSITION_INT", **POSITION)
    await recv(server)
    assert server.current_identity().confirmed
    assert server.stats.rejected["unknown_id"] == 20


async def test_pinned_udpin_peer_is_answered_from_the_start_and_only_it(
        closing: list[Link]) -> None:
    server = await open_link("udpin:127.0.0.1:0", 1, 191)
    assert isinstance(server, UdpLink)
    closing.append(server)
    autopilot, stranger = stranger_socket(), stranger_socket()
    try:
        server.pin_peer("127.0.0.1", autopilot.getsockname()[1])
        with pytest.raises(LinkError):
            server.use_identity(IdentityBook())
        server.send("HEARTBEAT", **HB)  # before the autopilot has said anything
        await asyncio.sleep(0.1)
        assert autopilot.recv(2048)
        addr = ("127.0.0.1", port_of(server))
        stranger.sendto(Codec(42, 1).encode("HEARTBEAT", HB), addr)
        autopilot.sendto(Codec(1, 1).encode("HEARTBEAT", HB), addr)
        assert (await recv(server)).src_system == 1
        assert server.stats.rejected["foreign_peer"] == 1
        assert await nothing_arrives(stranger)
    finally:
        autopilot.close()
        stranger.close()
