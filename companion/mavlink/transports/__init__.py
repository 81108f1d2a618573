"""Links by URL: the transport registry, :func:`parse_url` and :func:`open_link`.

Each transport class declares its URL schemes and parses the rest of its URLs
(:meth:`~companion.mavlink.transports.base.Link.parse`); :data:`TRANSPORTS` maps every
scheme to its class, so a new transport is one module and one entry in
:data:`_CLASSES`.
"""

from __future__ import annotations

import os

from companion.mavlink.signing import SigningConfig
from companion.mavlink.transports.base import Link, MavlinkLink, OpenOptions
from companion.mavlink.transports.serial import SerialLink
from companion.mavlink.transports.tcp import TcpLink
from companion.mavlink.transports.udp import UdpLink
from companion.mavlink.transports.virtual import VirtualBus, VirtualLink
from companion.mavlink.urls import LinkAddress, bad_url

__all__ = [
    "TRANSPORTS",
    "Link",
    "MavlinkLink",
    "OpenOptions",
    "SerialLink",
    "TcpLink",
    "UdpLink",
    "VirtualBus",
    "VirtualLink",
    "open_link",
    "parse_url",
]

#: The transports, in the order the URL error names their spellings.
_CLASSES: tuple[type[Link], ...] = (UdpLink, TcpLink, SerialLink, VirtualLink)
#: URL scheme -> transport class. ``udp`` is ``udpin``; serial devices given as
#: ``/dev/ttyX`` or ``COMn`` parse to scheme ``serial``.
TRANSPORTS: dict[str, type[Link]] = {s: cls for cls in _CLASSES for s in cls.schemes}


def parse_url(url: str) -> LinkAddress:
    """Parse a pymavlink-style link URL; raise :class:`ConfigError` naming it when bad.

    ``udpin:HOST:PORT`` (``udp:`` is the same), ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
    ``tcpin:HOST:PORT``, ``/dev/ttyX[,BAUD]`` or ``serial:/dev/ttyX[:BAUD]``. IPv6
    hosts go in brackets: ``udpin:[::1]:14550``. ``virtual:NAME`` is an in-process bus
    (tests, in-process runs): the two links opened with one name are its two ends.
    """
    text = url.strip()
    head, sep, rest = text.partition(":")
    scheme = head.lower()
    if sep and scheme in TRANSPORTS:
        return TRANSPORTS[scheme].parse(url, scheme, rest)
    for cls in _CLASSES:
        address = cls.parse_bare(url, text)
        if address is not None:
            return address
    *first, last = (cls.spelling for cls in _CLASSES)
    raise bad_url(url, f"expected {', '.join(first)} or {last}")


async def open_link(
    url: str,
    system_id: int,
    component_id: int,
    *,
    signing: SigningConfig | None = None,
    tlog_path: str | os.PathLike[str] | None = None,
) -> Link:
    """Open ``url`` as an asyncio :class:`Link` speaking MAVLink 2 as (system, component).

    Raises :class:`~companion.errors.ConfigError` for a malformed URL and
    :class:`~companion.errors.LinkError` when the transport cannot be opened. Every
    transport but ``virtual`` returns a :class:`MavlinkLink` (with an optional
    MAVProxy-compatible tlog at ``tlog_path``).
    """
    address = parse_url(url)
    transport = TRANSPORTS[address.scheme]
    return await transport.open(url, address,
                                OpenOptions(system_id, component_id, signing, tlog_path))
