"""UDP: ``udpin`` binds and locks onto the first valid peer; ``udpout`` has a fixed peer."""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from typing import TYPE_CHECKING, Any

from companion.errors import LinkError
from companion.mavlink.transports.base import MavlinkLink
from companion.mavlink.urls import LinkAddress

if TYPE_CHECKING:
    from typing import Self

    from companion.mavlink.codec import Codec
    from companion.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)

__all__ = ["UdpLink"]


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self._link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._link._on_datagram(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        log.debug("UDP error on %s: %s", self._link.url, exc)


class UdpLink(MavlinkLink):
    """``udpin`` (bind; lock onto the first valid peer) or ``udpout`` (fixed peer).

    Unlike pymavlink's udpin, which answers whoever sent last, replies only ever go to
    the peer locked onto; datagrams from any other address are dropped unread and
    counted as ``foreign_peer``. With signing required only a validly signed frame can
    lock the peer.

    A ``udpin`` link re-locks when its peer has been silent (no accepted frame) for
    more than ``relock_after_s``: the next datagram from another address that decodes
    to at least one accepted frame (validly signed, when signing is required) becomes
    the peer. That is how a restarted peer, which comes back from a new source port,
    is served again; a live peer cannot be taken over.
    """

    #: Silence (s) after which a udpin link accepts a new peer: three missed 1 Hz
    #: heartbeats, the companion's own link-loss criterion.
    RELOCK_AFTER_S = 3.0

    def __init__(self, url: str, codec: Codec, tlog: TlogWriter | None, *, listening: bool,
                 relock_after_s: float | None = None) -> None:
        super().__init__(codec, tlog)
        self.url = url
        self.listening = listening
        self.peer: tuple[str, int] | None = None
        self.relock_after_s = self.RELOCK_AFTER_S if relock_after_s is None else relock_after_s
        self.relocks = 0
        self._peer_heard = -float("inf")  # time.monotonic() of the peer's last accepted frame
        self._transport: asyncio.DatagramTransport | None = None

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port), e.g. to learn the port picked for ``udpin:HOST:0``."""
        if self._transport is None:
            raise LinkError("link not open")
        sock = self._transport.get_extra_info("sockname")
        return str(sock[0]), int(sock[1])

    @classmethod
    async def _from_address(
        cls, url: str, address: LinkAddress, codec: Codec, tlog: TlogWriter | None
    ) -> Self:
        link = cls(url, codec, tlog, listening=address.scheme == "udpin")
        await link._bind(address.host, address.port)
        return link

    async def _bind(self, host: str, port: int) -> None:
        loop = asyncio.get_running_loop()
        try:
            infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except OSError as exc:
            raise LinkError(f"{self.url}: cannot resolve {host!r}: {exc}") from exc
        family, _, _, _, sockaddr = infos[0]
        try:
            if self.listening:
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(host, port), family=family
                )
            else:
                self.peer = (str(sockaddr[0]), int(sockaddr[1]))
                anyhost = "::" if family == socket.AF_INET6 else "0.0.0.0"
                transport, _ = await loop.create_datagram_endpoint(
                    lambda: _UdpProtocol(self), local_addr=(anyhost, 0), family=family
                )
        except OSError as exc:
            raise LinkError(f"{self.url}: {exc}") from exc
        self._transport = transport

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        now = time.monotonic()
        if self.peer is not None and addr != self.peer:
            silent = now - self._peer_heard
            if not self.listening or silent <= self.relock_after_s:
                self.stats.reject("foreign_peer")
                return
            if not self._accept(data, stream=False):
                return  # the codec counted why; a peer is only taken on a valid frame
            log.warning("%s: peer %s:%d silent for %.1f s; re-locked onto %s:%d",
                        self.url, *self.peer, silent, *addr)
            self.peer = addr
            self.relocks += 1
            self._peer_heard = now
            return
        accepted = self._accept(data, stream=False)
        if accepted:
            self._peer_heard = now
        if self.peer is None and accepted:
            self.peer = addr
            log.info("%s: locked onto peer %s:%d", self.url, *addr)

    def _can_send(self) -> bool:
        return self.peer is not None and self._transport is not None

    def _write(self, frame: bytes) -> bool:
        assert self._transport is not None and self.peer is not None
        try:
            self._transport.sendto(frame, self.peer)
        except OSError as exc:
            log.debug("%s: sendto failed: %s", self.url, exc)
            return False
        return True

    async def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
        await super().close()
