"""A udpin link re-locks onto a restarted peer (a new source port), and only once the
old one has gone silent; when signing is required, only on a signed frame."""

from __future__ import annotations

import asyncio
import socket
from typing import Any

import pytest

from companion.mavlink.codec import Codec
from companion.mavlink.signing import SigningConfig
from companion.mavlink.transports import Link, UdpLink, open_link
from companion.testing.fake_autopilot import WAIT

HB: dict[str, Any] = {"type": 18, "autopilot": 8, "base_mode": 0, "custom_mode": 0,
                      "system_status": 4, "mavlink_version": 3}


def _port(link: Link) -> int:
    assert isinstance(link, UdpLink)
    return link.local_address[1]


@pytest.mark.timeout(30)
async def test_udpin_relocks_onto_a_new_peer_only_after_the_old_one_went_silent() -> None:
    server = await open_link("udpin:127.0.0.1:0", 1, 1)
    assert isinstance(server, UdpLink)
    server.relock_after_s = 0.4
    first = await open_link(f"udpout:127.0.0.1:{_port(server)}", 1, 191)
    second = await open_link(f"udpout:127.0.0.1:{_port(server)}", 1, 191)
    try:
        first.send("HEARTBEAT", **HB)
        await asyncio.wait_for(server.recv(), WAIT)
        second.send("HEARTBEAT", **HB)  # the first peer is alive: refused
        await asyncio.sleep(0.1)
        assert server.stats.rejected["foreign_peer"] == 1
        await asyncio.sleep(0.45)  # the first peer has gone quiet (killed)
        second.send("HEARTBEAT", **HB)
        await asyncio.wait_for(server.recv(), WAIT)
        assert server.relocks == 1
        server.send("HEARTBEAT", **HB)  # answers go to the new peer now
        assert (await asyncio.wait_for(second.recv(), WAIT)).name == "HEARTBEAT"
        first.send("HEARTBEAT", **HB)  # and the old one is the stranger
        await asyncio.sleep(0.1)
        assert server.stats.rejected["foreign_peer"] == 2
    finally:
        for link in (first, second, server):
            await link.close()


@pytest.mark.timeout(30)
async def test_signed_udpin_relocks_only_on_a_signed_frame() -> None:
    signing = SigningConfig(bytes(range(32)), require=True)
    server = await open_link("udpin:127.0.0.1:0", 1, 1, signing=signing)
    assert isinstance(server, UdpLink)
    server.relock_after_s = 0.2
    peer = await open_link(f"udpout:127.0.0.1:{_port(server)}", 1, 191, signing=signing)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        peer.send("HEARTBEAT", **HB)
        await asyncio.wait_for(server.recv(), WAIT)
        await asyncio.sleep(0.3)
        stranger.sendto(Codec(1, 191).encode("HEARTBEAT", HB), ("127.0.0.1", _port(server)))
        await asyncio.sleep(0.1)
        assert server.relocks == 0 and server.stats.rejected["unsigned"] == 1
        restarted = await open_link(f"udpout:127.0.0.1:{_port(server)}", 1, 191,
                                    signing=signing)
        try:
            restarted.send("HEARTBEAT", **HB)
            assert (await asyncio.wait_for(server.recv(), WAIT)).signed
            assert server.relocks == 1
        finally:
            await restarted.close()
    finally:
        stranger.close()
        await peer.close()
        await server.close()
