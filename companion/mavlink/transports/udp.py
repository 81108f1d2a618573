"""UDP: ``udpin`` binds and answers one peer; ``udpout`` has a fixed peer.

Which peer a ``udpin`` link answers is decided by an
:class:`~companion.mavlink.identity.IdentityBook` when one is attached (the companion
always attaches one: the autopilot is the address with a coherent autopilot stream);
without one (the sim autopilot, tools) it answers the first sender of a valid frame.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import time
from collections import deque
from typing import TYPE_CHECKING, Any

from companion.errors import LinkError
from companion.mavlink.identity import Identity, IdentityBook, may_precede_confirmation
from companion.mavlink.message import Message
from companion.mavlink.transports.base import MavlinkLink
from companion.mavlink.urls import LinkAddress, host_port

if TYPE_CHECKING:
    from typing import Self

    from companion.mavlink.codec import Codec
    from companion.mavlink.tlog import TlogWriter

log = logging.getLogger(__name__)

__all__ = ["UdpLink"]

Address = tuple[str, int]
#: Frames kept per candidate peer until it is locked onto (then delivered in order).
_PENDING_FRAMES = 64


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self._link = link

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self._link._on_datagram(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        log.debug("UDP error on %s: %s", self._link.url, exc)


class UdpLink(MavlinkLink):
    """``udpin`` (bind; answer one peer) or ``udpout`` (fixed peer).

    Unlike pymavlink's udpin, which answers whoever sent last, replies only ever go to
    one peer; datagrams from other addresses are not delivered (``foreign_peer``, or
    ``peer_<reason>`` when the identity book refused their sender).

    With an :class:`IdentityBook` (:meth:`use_identity`) the book picks the peer: the
    link delivers only the locked peer's traffic (a candidate's frames wait, at most
    64, until it is locked onto), sends a provisional peer heartbeats and stream
    requests only, and drops datagrams from other addresses unread while the locked
    peer is heard. :meth:`pin_peer` fixes the peer as ``udpout`` does.

    Without a book a ``udpin`` link locks onto the first sender of an accepted frame
    (validly signed, when signing is required) and re-locks when its peer has been
    silent (no accepted frame) for more than ``relock_after_s``: the next datagram
    from another address that decodes to an accepted frame becomes the peer. That is
    how the sim autopilot serves a restarted companion, which comes back from a new
    source port; a live peer cannot be taken over.
    """

    #: Silence (s) after which a udpin link accepts a new peer: three missed 1 Hz
    #: heartbeats, the companion's own link-loss criterion.
    RELOCK_AFTER_S = 3.0
    schemes = ("udpin", "udpout", "udp")
    spelling = "udpin:HOST:PORT, udpout:HOST:PORT"

    def __init__(self, url: str, codec: Codec, tlog: TlogWriter | None, *, listening: bool,
                 relock_after_s: float | None = None) -> None:
        super().__init__(codec, tlog)
        self.url = url
        self.listening = listening
        self.multi_peer = listening  # a bound socket hears anyone: a book picks the peer
        self.peer: tuple[str, int] | None = None
        self.relock_after_s = self.RELOCK_AFTER_S if relock_after_s is None else relock_after_s
        self.relocks = 0
        self.withheld = 0  # frames not sent: only heartbeats and stream requests go to a
        #                    provisional peer
        self.identity: IdentityBook | None = None
        self._trusted_peer = True  # anything may be sent to the peer (not provisional)
        self._locked_once = False
        self._pinned: frozenset[Address] = frozenset()
        self._pending: dict[Address, deque[tuple[Message, bytes]]] = {}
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
    def parse(cls, url: str, scheme: str, rest: str) -> LinkAddress:
        """``udpin:HOST:PORT`` (``udp:`` is the same) or ``udpout:HOST:PORT``."""
        host, port = host_port(url, rest, listening=scheme in ("udp", "udpin"))
        return LinkAddress("udpin" if scheme == "udp" else scheme, host=host, port=port)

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

    # -- who the peer is ----------------------------------------------------------------

    def use_identity(self, book: IdentityBook) -> None:
        """Let ``book`` choose the peer of this ``udpin`` link (the companion's side).

        A peer locked onto before (and whatever it delivered) is dropped: only the
        book's choice is served from now on.
        """
        if not self.listening or self._pinned:
            raise LinkError(f"{self.url}: the peer is fixed; no identity book needed")
        self.identity = book
        self.peer, self._trusted_peer = None, False
        while not self._queue.empty():
            self._queue.get_nowait()
            self.stats.reject("before_identity")

    def pin_peer(self, host: str, port: int) -> None:
        """Answer and listen to ``host:port`` only, from now on (``mavlink.peer``)."""
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except OSError as exc:
            raise LinkError(f"{self.url}: cannot resolve peer {host!r}: {exc}") from exc
        pinned = [(str(i[4][0]), int(i[4][1])) for i in infos]
        if self.peer not in pinned:  # whatever came from another first talker goes
            while not self._queue.empty():
                self._queue.get_nowait()
                self.stats.reject("before_identity")
        self._pinned = frozenset(pinned)
        self.peer, self._trusted_peer, self.identity = pinned[0], True, None
        log.info("%s: peer pinned to %s:%d", self.url, *pinned[0])

    def current_identity(self) -> Identity:
        """The identity book's decision now (the link follows it)."""
        if self.identity is None:
            raise LinkError(f"{self.url}: no identity book")
        return self._follow(time.monotonic())

    def _follow(self, now: float) -> Identity:
        assert self.identity is not None
        ident = self.identity.decide(now)
        peer = ident.address if ident.system is not None else None
        assert peer is None or isinstance(peer, tuple)
        if (peer, ident.trusted) == (self.peer, self._trusted_peer):
            return ident
        locked = ident.trusted and (peer != self.peer or not self._trusted_peer)
        self.peer, self._trusted_peer = peer, ident.trusted
        if locked and peer is not None:
            self.relocks += int(self._locked_once)
            self._locked_once = True
            held = self._pending.pop(peer, ())
            self._pending.clear()
            self._deliver(list(held))
        return ident

    def send(self, name: str, /, **fields: Any) -> None:
        if (not self._trusted_peer and self.peer is not None and not self._closed
                and not may_precede_confirmation(name, fields)):
            self.withheld += 1
            return
        super().send(name, **fields)

    # -- receiving ---------------------------------------------------------------------


    def _on_identified(self, data: bytes, addr: Address) -> None:
        """A datagram while an identity book chooses the peer."""
        assert self.identity is not None
        now = time.monotonic()
        live = self.identity.live_lock(now)
        if live is not None and addr != live:
            self.identity.drop_unread(addr, now)
            self.stats.reject("foreign_peer")
            return
        rej = self.stats.rejected
        total, unknown = rej.total(), rej["unknown_id"]
        frames = self.codec.decode_frames(data)
        # A well-formed frame of a message outside the dialect did not fail to parse.
        unparsed = (rej.total() - total) - (rej["unknown_id"] - unknown)
        verdict = self.identity.observe(addr, now, [m for m, _ in frames], unparsed)
        self._follow(now)
        if addr == self.peer and self._trusted_peer:
            self._peer_heard = now
            self._deliver(frames)
            return
        if verdict is not None:
            self.stats.reject(f"peer_{verdict}")
        elif frames:
            held = self._pending.get(addr)  # a candidate's frames wait for its lock
            if held is None:
                if len(self._pending) >= self.identity.rules.max_candidates:
                    del self._pending[next(iter(self._pending))]
                held = self._pending[addr] = deque(maxlen=_PENDING_FRAMES)
            held.extend(frames)

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.identity is not None:
            self._on_identified(data, addr)
            return
        now = time.monotonic()
        if self._pinned:
            if addr not in self._pinned:
                self.stats.reject("foreign_peer")
                return
            self.peer = addr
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
