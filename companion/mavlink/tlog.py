"""Telemetry logs in MAVProxy's ``.tlog`` layout: big-endian uint64 UNIX us + raw frame.

``mavlogdump.py`` and MAVProxy read what :class:`TlogWriter` writes; :func:`read_tlog`
reads it back with the project's own codec.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import struct
import time
from collections.abc import Iterator
from pathlib import Path

from companion.mavlink.codec import Codec, frame_length
from companion.mavlink.message import Message

log = logging.getLogger(__name__)

__all__ = ["TlogWriter", "read_tlog"]


class TlogWriter:
    """Appends frames in MAVProxy's ``.tlog`` layout: big-endian uint64 UNIX us + frame.

    Flushed after every frame, so a SIGKILL loses at most the frame being written. An
    unwritable path logs one warning and turns the writer into a no-op.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self._file: io.BufferedWriter | None
        try:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "ab")  # noqa: SIM115 - lives as long as the link
        except OSError as exc:
            log.warning("cannot write tlog %s (%s); continuing without it", self.path, exc)
            self._file = None

    def write(self, frame: bytes, when: float | None = None) -> None:
        """Log one raw frame stamped ``when`` (UNIX seconds; default now)."""
        if self._file is None:
            return
        stamp = int((time.time() if when is None else when) * 1e6)
        try:
            self._file.write(struct.pack(">Q", stamp) + frame)
            self._file.flush()
        except (OSError, ValueError) as exc:
            log.warning("tlog %s write failed (%s); tlog disabled", self.path, exc)
            self._close_quietly()

    def close(self) -> None:
        """Close the file (idempotent)."""
        self._close_quietly()

    def _close_quietly(self) -> None:
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.close()
            self._file = None


def read_tlog(path: str | os.PathLike[str]) -> Iterator[tuple[float, Message]]:
    """Yield ``(unix_time_s, message)`` from a ``.tlog``; undecodable records are skipped."""
    data = Path(path).read_bytes()
    codec = Codec(0, 0)
    pos = 0
    while pos + 8 + 3 <= len(data):
        (stamp,) = struct.unpack_from(">Q", data, pos)
        start = pos + 8
        total = frame_length(data, start)
        if total is None:
            log.warning("tlog %s: bad record at byte %d; stopping", os.fspath(path), pos)
            return
        for msg in codec.decode_recorded(data[start : start + total]):
            yield stamp / 1e6, msg
        pos = start + total
