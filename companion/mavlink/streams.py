"""The telemetry streams the companion asked for, watched until they come at the rate asked.

``MAV_CMD_SET_MESSAGE_INTERVAL`` is a COMMAND_LONG like any other: on a lossy link the
command is lost, and the autopilot goes on streaming at its own rate (ArduPlane's
``SRn_*`` defaults: SITL's GLOBAL_POSITION_INT at 4 Hz, WIND not at all). Decisions are
triggered by the position stream, so a lost request costs every decision instant
whose positions are late. Its COMMAND_ACK cannot say which stream it answers (it
carries the command id only, and the companion asks for several), so the watch judges
the effect instead: a stream counted at less than half the rate asked, over
``WINDOW_S`` of autopilot time after the request, is asked again; one that never
started is asked again after ``start_wait_s`` of wall time. The request is
idempotent. After ``MAX_ASKS`` requests in a row without the rate (an autopilot that
cannot produce the stream, or the bandwidth to send it), the stream is left at the
rate it comes at, and that is logged.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

log = logging.getLogger("companion.mavlink.vehicle")

__all__ = ["MAX_ASKS", "RATE_FRACTION", "WINDOW_S", "StreamWatch"]

#: Autopilot time (s) over which a stream's rate is judged after a request.
WINDOW_S = 5.0
#: A stream counted below this fraction of the rate asked is asked for again.
RATE_FRACTION = 0.5
#: Requests in a row without the rate before the watch gives up on a stream.
MAX_ASKS = 10


@dataclass(slots=True)
class _Stream:
    asks: int = 0
    asked_ap: float | None = None  # autopilot time of the last request (None: not known)
    asked_wall: float = 0.0
    arrivals: deque[float] = field(default_factory=deque)  # autopilot times since then
    given_up: bool = False


class StreamWatch:
    """Which of the streams asked for (``names``, at ``rate_hz``) must be asked for again.

    ``asked`` records a request, ``seen`` an arrival (at its autopilot time), and ``due``
    returns the streams to ask for again now."""

    def __init__(self, names: Iterable[str], rate_hz: float, start_wait_s: float) -> None:
        self.rate_hz = rate_hz
        self.start_wait_s = start_wait_s
        self._streams = {name: _Stream() for name in names}

    def __contains__(self, name: str) -> bool:
        return name in self._streams

    def asked(self, names: Iterable[str], now_ap: float | None, wall: float, *,
              fresh: bool = False) -> None:
        """Requests for ``names`` went out (``fresh``: a new connection or clock, so every
        stream starts over, given-up ones included)."""
        for name in names:
            s = self._streams[name]
            if fresh:
                s.asks, s.given_up = 0, False
            s.asks += 1
            s.asked_ap, s.asked_wall = now_ap, wall
            s.arrivals.clear()

    def seen(self, name: str, t_ap: float) -> None:
        s = self._streams.get(name)
        if s is None:
            return
        if s.asked_ap is None:
            s.asked_ap = t_ap  # asked before any autopilot time was known
        s.arrivals.append(t_ap)
        while s.arrivals and s.arrivals[0] <= t_ap - WINDOW_S:  # never counted again
            s.arrivals.popleft()

    def due(self, now_ap: float | None, wall: float) -> list[str]:
        """The streams to ask for again now: started but short of the rate over a whole
        window, or not started ``start_wait_s`` after the request."""
        out = []
        for name, s in self._streams.items():
            if s.given_up or s.asks == 0:
                continue
            if not s.arrivals:
                short = wall - s.asked_wall >= self.start_wait_s
            elif now_ap is None or s.asked_ap is None or now_ap - s.asked_ap < WINDOW_S:
                continue  # not a whole window since the request yet
            else:
                recent = sum(1 for t in s.arrivals if t > now_ap - WINDOW_S)
                short = recent < RATE_FRACTION * self.rate_hz * WINDOW_S
                if not short:
                    s.asks = 1  # at the rate: a later shortfall gets its own MAX_ASKS
                    continue
            if not short:
                continue
            if s.asks >= MAX_ASKS:
                s.given_up = True
                log.info("autopilot streams %s at %.1f Hz after %d requests for %g Hz",
                         name, len(s.arrivals) / WINDOW_S, s.asks, self.rate_hz)
                continue
            out.append(name)
        return out
