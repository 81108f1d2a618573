"""The link contract: the async :class:`Link` and its byte base.

Messages cross a link as :class:`~companion.mavlink.message.Message` records (name +
field dict), so nothing outside :mod:`companion.mavlink` touches pymavlink's objects
or its global dialect state. :class:`MavlinkLink` is the base of the byte transports
(udp, tcp, serial): a :class:`~companion.mavlink.codec.Codec` and an optional tlog over
``_write``.
"""

from __future__ import annotations

import asyncio
import logging
import os
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from companion.errors import LinkError
from companion.mavlink.codec import Codec
from companion.mavlink.identity import Identity, IdentityBook
from companion.mavlink.message import LinkStats, Message
from companion.mavlink.signing import SigningConfig
from companion.mavlink.tlog import TlogWriter
from companion.mavlink.urls import LinkAddress, bad_url

if TYPE_CHECKING:
    from typing import Self

log = logging.getLogger(__name__)

__all__ = ["Link", "MavlinkLink", "OpenOptions"]


@dataclass(frozen=True, slots=True)
class OpenOptions:
    """How to open a link: the identity it speaks as, signing, and an optional tlog."""

    system_id: int
    component_id: int
    signing: SigningConfig | None = None
    tlog_path: str | os.PathLike[str] | None = None


class Link(ABC):
    """An async MAVLink endpoint with a fixed own identity (system, component).

    A transport is one subclass: it declares the URL ``schemes`` it opens and parses
    the rest of its URLs (:meth:`parse`); the registry
    (:mod:`companion.mavlink.transports`) collects them. Its capabilities are
    attributes: ``multi_peer`` when it hears several peers and answers one (a listening
    UDP socket), which an :class:`IdentityBook` then chooses (:meth:`use_identity`,
    :meth:`pin_peer`, :meth:`current_identity`).
    """

    #: The URL schemes (before the first ``:``) this transport opens.
    schemes: ClassVar[tuple[str, ...]] = ()
    #: How its URLs are spelled, for the error naming every accepted spelling.
    spelling: ClassVar[str] = ""
    #: It hears several peers and answers one, chosen by an identity book.
    multi_peer: bool = False
    #: Silence (s) after which a multi-peer link accepts a new peer.
    relock_after_s: float = 3.0

    def __init__(self, system_id: int, component_id: int) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.stats = LinkStats()

    @abstractmethod
    async def recv(self) -> Message:
        """Wait for the next accepted message."""

    @abstractmethod
    def send(self, name: str, /, **fields: Any) -> None:
        """Queue ``name`` with ``fields`` from this link's own identity (never blocks)."""

    def send_as(self, component_id: int, name: str, /, **fields: Any) -> None:
        """Send from another component of the same system (the sim's radar, sensor)."""
        saved = self.component_id
        self.component_id = component_id
        try:
            self.send(name, **fields)
        finally:
            self.component_id = saved

    def set_system_id(self, system_id: int) -> None:
        """Speak as ``system_id`` from now on (a companion adopts its vehicle's id)."""
        self.system_id = system_id

    @classmethod
    def parse(cls, url: str, scheme: str, rest: str) -> LinkAddress:
        """The address of ``url`` (``scheme:rest``, ``scheme`` one of :attr:`schemes`,
        lower-cased); raise :class:`~companion.errors.ConfigError` when malformed."""
        raise bad_url(url, f"{cls.__name__} opens no URL")

    @classmethod
    def parse_bare(cls, url: str, text: str) -> LinkAddress | None:
        """The address of a URL without a scheme (a serial device), if it is this
        transport's."""
        return None

    def use_identity(self, book: IdentityBook) -> None:
        """Let ``book`` choose the peer of a ``multi_peer`` link."""
        raise LinkError(f"{type(self).__name__} has one peer: no identity book needed")

    def pin_peer(self, host: str, port: int) -> None:
        """Answer and listen to ``host:port`` only (a ``multi_peer`` link)."""
        raise LinkError(f"{type(self).__name__} has one peer: nothing to pin")

    def current_identity(self) -> Identity:
        """The identity book's decision now (a ``multi_peer`` link follows it)."""
        raise LinkError(f"{type(self).__name__} has no identity book")

    @classmethod
    async def open(cls, url: str, address: LinkAddress, options: OpenOptions) -> Link:
        """Open ``address`` (parsed from ``url``) as this transport: the factory
        :func:`~companion.mavlink.transports.open_link` calls."""
        raise LinkError(f"{url}: {cls.__name__} cannot be opened from a URL")

    async def close(self) -> None:  # noqa: B027 - optional hook
        """Release the transport."""


_QUEUE_SIZE = 4096


class _Closed:
    """Queue sentinel: the transport is gone."""


class MavlinkLink(Link):
    """A :class:`Link` over a byte transport, using a :class:`Codec` and an optional tlog.

    Subclasses provide ``_write(frame) -> bool`` and call ``_accept(data, stream=...)``
    with what arrives. ``stats`` is the codec's: link-level rejections
    (``foreign_peer``, ``overflow``) land in the same counter.
    """

    def __init__(self, codec: Codec, tlog: TlogWriter | None) -> None:
        super().__init__(codec.system_id, codec.component_id)
        self.codec = codec
        self.stats = codec.stats
        self.unsent = 0  # frames dropped because there was nowhere to send them
        self._tlog = tlog
        self._queue: asyncio.Queue[Message | _Closed] = asyncio.Queue(_QUEUE_SIZE)
        self._closed = False

    @classmethod
    async def open(cls, url: str, address: LinkAddress, options: OpenOptions) -> Self:
        """A codec for (system, component) with ``signing``, a tlog if asked, and the
        transport opened by the subclass's ``_from_address``."""
        codec = Codec(options.system_id, options.component_id, options.signing)
        tlog = TlogWriter(options.tlog_path) if options.tlog_path is not None else None
        try:
            link = await cls._from_address(url, address, codec, tlog)
        except BaseException:
            if tlog is not None:
                tlog.close()
            raise
        log.info("opened MAVLink link %s as %d/%d", url, options.system_id,
                 options.component_id)
        return link

    @classmethod
    async def _from_address(
        cls, url: str, address: LinkAddress, codec: Codec, tlog: TlogWriter | None
    ) -> Self:
        """Construct the link and open its transport (bind, connect, open the port)."""
        raise LinkError(f"{url}: {cls.__name__} cannot be opened from a URL")

    async def recv(self) -> Message:
        item = await self._queue.get()
        if isinstance(item, _Closed):
            self._queue.put_nowait(item)  # every later recv() fails too
            raise LinkError("MAVLink link closed")
        return item

    def set_system_id(self, system_id: int) -> None:
        """Speak as ``system_id`` from now on (the vehicle's id, learned from its heartbeat)."""
        self.codec.set_system_id(system_id)
        self.system_id = system_id

    def send(self, name: str, /, **fields: Any) -> None:
        if self._closed:
            raise LinkError("MAVLink link closed")
        if not self._can_send():
            self.unsent += 1
            return
        frame = self.codec.encode(name, fields, component_id=self.component_id)
        if self._write(frame):
            if self._tlog is not None:
                self._tlog.write(frame)
        else:
            self.stats.sent -= 1
            self.unsent += 1

    def _can_send(self) -> bool:
        return True

    def _write(self, frame: bytes) -> bool:
        raise NotImplementedError

    def _accept(self, data: bytes, *, stream: bool) -> int:
        """Decode ``data``, log and queue what is accepted; return how many were."""
        frames = self.codec.feed_frames(data) if stream else self.codec.decode_frames(data)
        self._deliver(frames)
        return len(frames)

    def _deliver(self, frames: list[tuple[Message, bytes]]) -> None:
        """Log and queue accepted frames (the oldest queued is dropped when full)."""
        for msg, raw in frames:
            if self._tlog is not None:
                self._tlog.write(raw)
            if self._queue.full():
                self._queue.get_nowait()
                self.stats.reject("overflow")
            self._queue.put_nowait(msg)

    def _mark_closed(self) -> None:
        if not self._closed:
            self._closed = True
            if self._queue.full():
                self._queue.get_nowait()
            self._queue.put_nowait(_Closed())

    async def close(self) -> None:
        self._mark_closed()
        if self._tlog is not None:
            self._tlog.close()
