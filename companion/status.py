"""Live status of the companion: one line refreshed in place on a terminal.

On a TTY the line (mode, range to the estimate, estimate error std, control, decision
time) is rewritten with ``\\r`` every decision; otherwise (a pipe, a service log) a
plain log line is emitted every ``interval_s`` seconds instead, so logs stay readable.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from typing import TextIO

from companion.decision_log import DecisionRecord

log = logging.getLogger(__name__)

__all__ = ["StatusLine", "format_status"]


def _fmt(x: float, spec: str, unit: str = "") -> str:
    return f"{x:{spec}}{unit}" if math.isfinite(x) else "--"


def format_status(rec: DecisionRecord) -> str:
    """The status text of one decision (no line ending)."""
    std = rec.estimate.position_std if rec.estimate is not None else math.nan
    cmd = "" if rec.commanded else " (not commanding)"
    return (
        f"t={rec.time:7.1f}s {rec.mode:<5} range={_fmt(rec.range_to_estimate, '6.0f', 'm')} "
        f"err_std={_fmt(std, '5.1f', 'm')} a={rec.control.accel:+4.1f} "
        f"phi={math.degrees(rec.control.bank):+5.1f}deg "
        f"dec={rec.decision_time_s * 1e3:5.1f}ms{cmd}"
    )


class StatusLine:
    """A decision sink showing the latest decision (in place on a TTY, else periodically)."""

    def __init__(self, stream: TextIO | None = None, *, interval_s: float = 5.0,
                 tty: bool | None = None) -> None:
        self._stream = stream if stream is not None else sys.stdout
        self._tty = self._stream.isatty() if tty is None else tty
        self._interval = interval_s
        self._last_log = -math.inf
        self._width = 0
        self.last: str | None = None

    def __call__(self, record: DecisionRecord) -> None:
        text = format_status(record)
        self.last = text
        if self._tty:
            pad = max(0, self._width - len(text))
            self._width = len(text)
            try:
                self._stream.write("\r" + text + " " * pad)
                self._stream.flush()
            except (OSError, ValueError):
                self._tty = False
            return
        now = time.monotonic()
        if now - self._last_log >= self._interval:
            self._last_log = now
            log.info("%s", text)

    def clear(self) -> None:
        """Blank the in-place line (before something else is written to the terminal)."""
        if self._tty and self._width:
            try:
                self._stream.write("\r" + " " * self._width + "\r")
                self._stream.flush()
            except (OSError, ValueError):
                self._tty = False
            self._width = 0

    def attach_to_logging(self) -> None:
        """Have log lines blank the status line first (it is redrawn at the next decision)."""
        if self._tty:
            for handler in logging.getLogger().handlers:
                handler.addFilter(_ClearStatus(self))

    def close(self) -> None:
        """End the in-place line so later output starts on a fresh line."""
        if self._tty and self._width:
            try:
                self._stream.write("\n")
                self._stream.flush()
            except (OSError, ValueError):
                pass
            self._width = 0


class _ClearStatus(logging.Filter):
    """A handler filter that clears the live status line before a record is emitted."""

    def __init__(self, status: StatusLine) -> None:
        super().__init__()
        self._status = status

    def filter(self, record: logging.LogRecord) -> bool:
        self._status.clear()
        return True
