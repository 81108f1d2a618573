"""An in-process bus for socket-free tests and runs: what one end sends, the other receives.

No codec: fields pass as given (tests that need wire fidelity use a codec link). As
a URL, ``virtual:NAME``: the first link opened with a name waits as end ``a`` of a
new bus, the second becomes its end ``b``.
"""

from __future__ import annotations

import asyncio
import logging
import re
from typing import Any

from companion.errors import ConfigError
from companion.mavlink.message import Message
from companion.mavlink.transports.base import Link, OpenOptions
from companion.mavlink.urls import LinkAddress, bad_url

log = logging.getLogger(__name__)

__all__ = ["VirtualBus", "VirtualLink"]

#: Buses opened by URL whose end ``b`` has not been taken yet, by name.
_waiting: dict[str, VirtualBus] = {}


class VirtualBus:
    """A two-ended in-process bus: ``bus.a`` and ``bus.b`` are :class:`Link` objects."""

    def __init__(self, a_ids: tuple[int, int], b_ids: tuple[int, int]) -> None:
        qa: asyncio.Queue[Message] = asyncio.Queue()
        qb: asyncio.Queue[Message] = asyncio.Queue()
        self.a: Link = VirtualLink(a_ids, inbox=qa, outbox=qb)
        self.b: Link = VirtualLink(b_ids, inbox=qb, outbox=qa)


class VirtualLink(Link):
    """One end of a :class:`VirtualBus`."""

    schemes = ("virtual",)
    spelling = "virtual:NAME"

    def __init__(
        self,
        ids: tuple[int, int],
        inbox: asyncio.Queue[Message],
        outbox: asyncio.Queue[Message],
    ) -> None:
        super().__init__(*ids)
        self._inbox = inbox
        self._outbox = outbox

    @classmethod
    def parse(cls, url: str, scheme: str, rest: str) -> LinkAddress:
        """``virtual:NAME`` (letters, digits, ``_``, ``.``, ``-``)."""
        if not re.fullmatch(r"[\w.-]+", rest):
            raise bad_url(url, "expected virtual:NAME")
        return LinkAddress("virtual", name=rest)

    @classmethod
    async def open(cls, url: str, address: LinkAddress, options: OpenOptions) -> Link:
        """End ``a`` of a new bus named ``address.name``, or end ``b`` of the waiting one.

        No frames cross the bus, so there is nothing to sign (refused rather than
        silently unsigned) and nothing to log in a tlog (ignored).
        """
        if options.signing is not None:
            raise ConfigError(f"{url}: a virtual link carries no frames to sign",
                              key="mavlink.signing")
        if options.tlog_path is not None:
            log.debug("%s: a virtual link writes no tlog", url)
        bus = _waiting.pop(address.name, None)
        if bus is None:
            bus = VirtualBus((options.system_id, options.component_id), (0, 0))
            _waiting[address.name] = bus
            return bus.a
        bus.b.set_system_id(options.system_id)
        bus.b.component_id = options.component_id
        return bus.b

    def take_pending(self) -> list[Message]:
        """Every message waiting here, without waiting (for synchronous tests)."""
        out = []
        while not self._inbox.empty():
            out.append(self._inbox.get_nowait())
        self.stats.received += len(out)
        return out

    async def recv(self) -> Message:
        msg = await self._inbox.get()
        self.stats.received += 1
        return msg

    def send(self, name: str, /, **fields: Any) -> None:
        self.stats.sent += 1
        self._outbox.put_nowait(
            Message(name, dict(fields), src_system=self.system_id, src_component=self.component_id)
        )
