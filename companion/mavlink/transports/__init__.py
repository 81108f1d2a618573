"""Links by URL: the transport registry and :func:`open_link`.

:data:`TRANSPORTS` maps each URL scheme :func:`~companion.mavlink.urls.parse_url`
accepts to the :class:`~companion.mavlink.transports.base.Link` class that opens it
(its public ``open`` classmethod); a new transport is one more entry.
"""

from __future__ import annotations

import os

from companion.mavlink.signing import SigningConfig
from companion.mavlink.transports.base import Link, MavlinkLink, OpenOptions
from companion.mavlink.transports.serial import SerialLink
from companion.mavlink.transports.tcp import TcpLink
from companion.mavlink.transports.udp import UdpLink
from companion.mavlink.transports.virtual import VirtualBus, VirtualLink
from companion.mavlink.urls import parse_url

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
]

#: URL scheme -> transport class. ``udp`` is ``udpin``; serial devices given as
#: ``/dev/ttyX`` or ``COMn`` parse to scheme ``serial``.
TRANSPORTS: dict[str, type[Link]] = {
    "udpin": UdpLink,
    "udpout": UdpLink,
    "udp": UdpLink,
    "tcp": TcpLink,
    "tcpin": TcpLink,
    "serial": SerialLink,
    "virtual": VirtualLink,
}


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
