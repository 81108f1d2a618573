"""MAVLink 2 signing: the shared secret, the policy for unsigned input, key files.

The signature checks themselves are the codec's; this module holds the configuration
and the timestamp clock both ends of a signed link agree on.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from companion.errors import ConfigError

log = logging.getLogger(__name__)

__all__ = ["NEW_STREAM_WINDOW", "SIGNING_EPOCH", "SigningConfig", "signing_timestamp"]

#: MAVLink signing timestamps count 10 us units since 2015-01-01T00:00:00Z.
SIGNING_EPOCH = 1420070400
#: A new stream's first timestamp may lag ours by at most one minute (as pymavlink).
NEW_STREAM_WINDOW = 60 * 100_000
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


def signing_timestamp() -> int:
    """Now as a MAVLink signing timestamp (10 us units since :data:`SIGNING_EPOCH`)."""
    return int((max(time.time(), SIGNING_EPOCH) - SIGNING_EPOCH) * 100_000)


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """MAVLink 2 signing: the 32-byte secret, whether unsigned input is refused, link id."""

    key: bytes
    require: bool
    link_id: int = 0

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise ConfigError("signing key must be 32 bytes", key="mavlink.signing.key_file")
        if not 0 <= self.link_id <= 255:
            raise ConfigError("signing link_id must be 0..255", key="mavlink.signing.link_id")

    @classmethod
    def from_key_file(cls, path: str | os.PathLike[str], require: bool) -> SigningConfig:
        """Read a key file: one line, 64 hex digits (the key) or a passphrase (SHA-256'd).

        The passphrase hashing matches MAVProxy's ``signing setup PASSPHRASE``.
        """
        where = os.fspath(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
            mode = os.stat(path).st_mode
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read signing key file: {exc}", source=where) from exc
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        if len(lines) != 1:
            raise ConfigError("signing key file must hold exactly one non-empty line", source=where)
        if mode & 0o077:
            log.warning("signing key file %s is readable by group/others (chmod 600 it)", where)
        line = lines[0]
        if _HEX_KEY.fullmatch(line):
            key = bytes.fromhex(line)
        else:
            key = hashlib.sha256(line.encode("utf-8")).digest()
        return cls(key=key, require=require)
