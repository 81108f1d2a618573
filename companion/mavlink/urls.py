"""Link URLs as pymavlink spells them: the parsed :class:`LinkAddress` and the pieces
the transports parse their own part with.

Each transport declares its URL schemes and parses the rest after ``scheme:``
(:meth:`companion.mavlink.transports.base.Link.parse`);
:func:`companion.mavlink.transports.parse_url` picks the transport. Parsing is
separate from opening so a malformed URL is reported as bad input before anything
(a log directory, a socket) is created.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from companion.errors import ConfigError

__all__ = ["DEFAULT_BAUD", "LinkAddress", "bad_url", "baud", "host_port"]

DEFAULT_BAUD = 115200


@dataclass(frozen=True, slots=True)
class LinkAddress:
    """A parsed link URL: ``scheme`` with host/port, a serial ``device`` and ``baud``,
    or the ``name`` of an in-process virtual bus."""

    scheme: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD
    name: str = ""


def bad_url(url: str, why: str) -> ConfigError:
    """The error for a malformed link URL ``url``: ``why`` names what was expected."""
    return ConfigError(f"bad MAVLink URL {url!r}: {why}", key="mavlink")


def host_port(url: str, rest: str, *, listening: bool) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 hosts in brackets: ``[::1]:14550``); port 0 only when
    ``listening`` (the system picks one)."""
    match = re.fullmatch(r"\[([^\]]+)\]:(\d+)|([^:\[\]]+):(\d+)", rest)
    if match is None:
        raise bad_url(url, "expected HOST:PORT")
    host = match.group(1) or match.group(3)
    port = int(match.group(2) or match.group(4))
    if not (0 if listening else 1) <= port <= 65535:
        raise bad_url(url, f"port {port} out of range")
    return host, port


def baud(url: str, text: str) -> int:
    """A serial baud rate (:data:`DEFAULT_BAUD` when ``text`` is empty)."""
    if not text:
        return DEFAULT_BAUD
    if not text.isdigit() or int(text) <= 0:
        raise bad_url(url, f"bad baud rate {text!r}")
    return int(text)
