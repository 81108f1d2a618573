"""Link URLs as pymavlink spells them, parsed into a :class:`LinkAddress`.

Parsing is separate from opening so a malformed URL is reported as bad input before
anything (a log directory, a socket) is created.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from companion.errors import ConfigError

__all__ = ["DEFAULT_BAUD", "LinkAddress", "Scheme", "parse_url"]

Scheme = Literal["udpin", "udpout", "tcp", "tcpin", "serial", "virtual"]
DEFAULT_BAUD = 115200


@dataclass(frozen=True, slots=True)
class LinkAddress:
    """A parsed link URL: ``scheme`` with host/port, a serial ``device`` and ``baud``,
    or the ``name`` of an in-process virtual bus."""

    scheme: Scheme
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD
    name: str = ""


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
    if sep and scheme in ("udp", "udpin", "udpout", "tcp", "tcpin"):
        host, port = _host_port(url, rest, listening=scheme in ("udp", "udpin", "tcpin"))
        kind: Scheme = "udpin" if scheme == "udp" else scheme  # type: ignore[assignment]
        return LinkAddress(kind, host=host, port=port)
    if scheme == "serial" and sep:
        match = re.fullmatch(r"(.+?)(?:[:,](\d*))?", rest)
        if match is None:
            raise ConfigError(
                f"bad MAVLink URL {url!r}: expected serial:DEVICE[:BAUD]", key="mavlink"
            )
        return LinkAddress("serial", device=match.group(1), baud=_baud(url, match.group(2) or ""))
    if scheme == "virtual" and sep:
        if not re.fullmatch(r"[\w.-]+", rest):
            raise ConfigError(f"bad MAVLink URL {url!r}: expected virtual:NAME", key="mavlink")
        return LinkAddress("virtual", name=rest)
    if text.startswith("/dev/") or re.fullmatch(r"COM\d+(,\d+)?", text, re.IGNORECASE):
        device, _, baud = text.partition(",")
        return LinkAddress("serial", device=device, baud=_baud(url, baud))
    raise ConfigError(
        f"bad MAVLink URL {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
        "tcp:HOST:PORT, tcpin:HOST:PORT, a serial device or virtual:NAME",
        key="mavlink",
    )


def _host_port(url: str, rest: str, *, listening: bool) -> tuple[str, int]:
    match = re.fullmatch(r"\[([^\]]+)\]:(\d+)|([^:\[\]]+):(\d+)", rest)
    if match is None:
        raise ConfigError(f"bad MAVLink URL {url!r}: expected HOST:PORT", key="mavlink")
    host = match.group(1) or match.group(3)
    port = int(match.group(2) or match.group(4))
    if not (0 if listening else 1) <= port <= 65535:
        raise ConfigError(f"bad MAVLink URL {url!r}: port {port} out of range", key="mavlink")
    return host, port


def _baud(url: str, text: str) -> int:
    if not text:
        return DEFAULT_BAUD
    if not text.isdigit() or int(text) <= 0:
        raise ConfigError(f"bad MAVLink URL {url!r}: bad baud rate {text!r}", key="mavlink")
    return int(text)
