"""Backend-neutral MAVLink link: messages as plain records, an async ``Link`` ABC.

Messages cross the link as :class:`Message` records (name + field dict) so nothing
outside :mod:`companion.link.mavlink` touches pymavlink's objects or its global
dialect state. :class:`VirtualBus` connects two in-process endpoints for tests.
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True, slots=True)
class Message:
    """One MAVLink message: ``name`` as in the XML (``"GLOBAL_POSITION_INT"``) and its fields.

    Field values are the wire values (ints as sent, floats as float32 rounded by the
    codec when the message went through one); arrays (``q``) are lists.
    """

    name: str
    fields: Mapping[str, Any]
    src_system: int = 0
    src_component: int = 0
    signed: bool = False

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.fields.get(key, default)


@dataclass(slots=True)
class LinkStats:
    """Counters a link keeps: what it accepted, sent, and rejected by reason."""

    received: int = 0
    sent: int = 0
    rejected: Counter[str] = field(default_factory=Counter)

    def reject(self, reason: str) -> None:
        self.rejected[reason] += 1


class Link(ABC):
    """An async MAVLink endpoint with a fixed own identity (system, component)."""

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

    async def close(self) -> None:  # noqa: B027 - optional hook
        """Release the transport."""


class VirtualBus:
    """A two-ended in-process bus: what one end sends, the other receives.

    ``bus.a`` and ``bus.b`` are :class:`Link` objects. Without a codec the fields pass
    as given; tests that need wire fidelity use the pymavlink-backed codec link.
    """

    def __init__(self, a_ids: tuple[int, int], b_ids: tuple[int, int]) -> None:
        qa: asyncio.Queue[Message] = asyncio.Queue()
        qb: asyncio.Queue[Message] = asyncio.Queue()
        self.a: Link = _VirtualEnd(a_ids, inbox=qa, outbox=qb)
        self.b: Link = _VirtualEnd(b_ids, inbox=qb, outbox=qa)


class _VirtualEnd(Link):
    def __init__(
        self,
        ids: tuple[int, int],
        inbox: asyncio.Queue[Message],
        outbox: asyncio.Queue[Message],
    ) -> None:
        super().__init__(*ids)
        self._inbox = inbox
        self._outbox = outbox

    async def recv(self) -> Message:
        msg = await self._inbox.get()
        self.stats.received += 1
        return msg

    def send(self, name: str, /, **fields: Any) -> None:
        self.stats.sent += 1
        self._outbox.put_nowait(
            Message(name, dict(fields), src_system=self.system_id, src_component=self.component_id)
        )
