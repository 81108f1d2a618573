"""The package's records: a received or sent :class:`Message`, and a link's :class:`LinkStats`.

They sit below the codec, the tlog and the transports (as httpx keeps its ``Request``
and ``Response`` in ``_models.py``), so nothing that only reads or writes messages
depends on how they travel.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["LinkStats", "Message"]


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
