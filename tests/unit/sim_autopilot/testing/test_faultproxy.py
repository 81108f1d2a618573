"""The fault proxy itself: rates, seeding, reordering, jitter, blackouts, one upstream
socket per client (``sim_autopilot/testing/faultproxy.py``, over loopback UDP)."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from sim_autopilot.testing.faultproxy import TO_CLIENT, TO_SERVER, FaultProxy, Faults

pytestmark = pytest.mark.timeout(30)


class _Sink(asyncio.DatagramProtocol):
    """A UDP endpoint that records what it receives (and can echo it back)."""

    def __init__(self, echo: bool = False) -> None:
        self.got: list[tuple[float, bytes, tuple[str, int]]] = []
        self.echo = echo
        self.transport: asyncio.DatagramTransport | None = None
        self.arrived = asyncio.Event()

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def send(self, data: bytes, port: int) -> None:
        """``data`` to ``port`` on 127.0.0.1 (the proxy's)."""
        assert self.transport is not None
        self.transport.sendto(data, ("127.0.0.1", port))

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.got.append((asyncio.get_running_loop().time(), data, addr))
        self.arrived.set()
        if self.echo and self.transport is not None:
            self.transport.sendto(data, addr)


async def _endpoint(echo: bool = False) -> tuple[_Sink, int]:
    loop = asyncio.get_running_loop()
    transport, proto = await loop.create_datagram_endpoint(
        lambda: _Sink(echo), local_addr=("127.0.0.1", 0))
    return proto, int(transport.get_extra_info("sockname")[1])


def _frame(i: int, msg_id: int = 0) -> bytes:
    """A fake MAVLink 2 frame carrying ``msg_id`` and a 4-byte index."""
    return bytes([0xFD, 4, 0, 0, 0, 1, 1, msg_id & 0xFF, (msg_id >> 8) & 0xFF,
                  msg_id >> 16]) + i.to_bytes(4, "little") + b"\0\0"


def _index(data: bytes) -> int:
    return int.from_bytes(data[10:14], "little")


async def _settle(sink: _Sink, count: int, timeout: float = 3.0) -> None:
    deadline = asyncio.get_running_loop().time() + timeout
    while len(sink.got) < count and asyncio.get_running_loop().time() < deadline:
        await asyncio.sleep(0.02)
    await asyncio.sleep(0.05)


async def test_proxy_is_transparent_without_faults() -> None:
    _, port = await _endpoint(echo=True)
    async with FaultProxy(("127.0.0.1", port), record=True) as proxy:
        client, _ = await _endpoint()
        for i in range(50):
            client.send(_frame(i), proxy.port)
        await _settle(client, 50)
        assert [_index(d) for _, d, _ in client.got] == list(range(50))
        assert proxy.counters[TO_SERVER].delivered == 50
        assert proxy.counters[TO_CLIENT].delivered == 50
        assert proxy.sessions == 1
        assert len(proxy.where(TO_SERVER)) == 50


async def test_proxy_loss_and_duplicates_at_their_rates_and_seeded() -> None:
    patterns = []
    for _ in range(2):
        server, port = await _endpoint()
        faults = Faults(loss=0.3, duplicate=0.2)
        async with FaultProxy(("127.0.0.1", port), to_server=faults, seed=7,
                                 record=True) as proxy:
            client, _ = await _endpoint()
            n = 2000
            for i in range(n):
                client.send(_frame(i), proxy.port)
                if i % 100 == 99:
                    await asyncio.sleep(0.01)
            c = proxy.counters[TO_SERVER]
            await _settle(server, c.delivered)
            assert c.received == n
            assert 0.26 < c.lost / n < 0.34
            assert 0.16 < c.duplicated / (n - c.lost) < 0.24
            assert c.delivered == n - c.lost + c.duplicated == len(server.got)
            patterns.append([p.fate for p in proxy.packets])
    assert patterns[0] == patterns[1]  # the same seed, the same fate for datagram i


async def test_proxy_reorders_and_jitters_within_bounds() -> None:
    server, port = await _endpoint()
    async with FaultProxy(("127.0.0.1", port),
                             to_server=Faults(reorder=0.2, jitter_s=0.05)) as proxy:
        client, _ = await _endpoint()
        loop = asyncio.get_running_loop()
        sent: dict[int, float] = {}
        for i in range(300):
            sent[i] = loop.time()
            client.send(_frame(i), proxy.port)
            await asyncio.sleep(0.002)
        await _settle(server, 300)
        order = [_index(d) for _, d, _ in server.got]
        assert sorted(order) == list(range(300))  # nothing lost, nothing doubled
        assert order != list(range(300))
        delays = [t - sent[_index(d)] for t, d, _ in server.got]
        assert max(delays) < 0.05 + 0.05 + 0.2  # jitter + reorder hold + scheduling slack
        assert proxy.counters[TO_SERVER].reordered > 20


async def test_proxy_blackout_per_direction_and_message_id() -> None:
    server, port = await _endpoint(echo=True)
    async with FaultProxy(("127.0.0.1", port), record=True) as proxy:
        client, _ = await _endpoint()
        proxy.block(TO_CLIENT, 0.3, msg_ids={7})  # only id 7, only downlink
        for i in range(10):
            client.send(_frame(i, msg_id=7 if i % 2 else 3), proxy.port)
        await _settle(client, 5)
        assert len(server.got) == 10
        assert sorted(_index(d) for _, d, _ in client.got) == [0, 2, 4, 6, 8]
        await asyncio.sleep(0.35)  # the window is over
        client.send(_frame(11, msg_id=7), proxy.port)
        await _settle(client, 6)
        assert _index(client.got[-1][1]) == 11
        assert proxy.counters[TO_CLIENT].blacked_out == 5
        proxy.block("both")
        client.send(_frame(12), proxy.port)
        await asyncio.sleep(0.1)
        assert len(server.got) == 11 and proxy.counters[TO_SERVER].blacked_out == 1


async def test_proxy_gives_each_client_its_own_upstream_port() -> None:
    server, port = await _endpoint(echo=True)
    async with FaultProxy(("127.0.0.1", port)) as proxy:
        a, _ = await _endpoint()
        b, _ = await _endpoint()
        a.send(_frame(1), proxy.port)
        await _settle(a, 1)
        b.send(_frame(2), proxy.port)
        await _settle(b, 1)
        assert proxy.sessions == 2
        assert server.got[0][2] != server.got[1][2]  # as a restarted client would look
        assert [_index(d) for _, d, _ in a.got] == [1] and [_index(d) for _, d, _ in b.got] == [2]
