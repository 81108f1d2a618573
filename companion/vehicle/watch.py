"""Autopilot presence, arming, mode and health, from its heartbeat and FENCE_STATUS
(decoded by the port)."""

from __future__ import annotations

import math

__all__ = ["AutopilotWatch"]

#: Stand-down reasons (each held until a fresh hand-over; see :class:`AutopilotWatch`).
FENCE_BREACH = "fence breach"
CRITICAL = "autopilot critical"
FENCE_GUIDED = "GUIDED entered by the fence"


class AutopilotWatch:
    """Whether the companion may command: the autopilot is heard, armed, in GUIDED, and
    not standing the companion down.

    The companion stands down while FENCE_STATUS reports a breach, while the HEARTBEAT's
    ``system_status`` is MAV_STATE_CRITICAL or worse (a failsafe), and in a GUIDED the
    fence entered (GUIDED entered during a breach: FENCE_ACTION 6). Each holds, with the
    first reason, until a fresh hand-over: a switch into GUIDED with the condition gone
    (so out of GUIDED and back in, by the pilot).
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.up = False
        self.ever_seen = False
        self.armed = False
        self.guided = False
        self.mode_name = "unknown"
        self.fence_breach = False
        self.critical = False
        self.stand_down = ""  # the held stand-down's reason, "" for none
        self._last = -math.inf

    @property
    def guided_armed(self) -> bool:
        return self.armed and self.guided

    @property
    def may_command(self) -> bool:
        return self.up and self.guided_armed and not self.stand_down

    def why_not(self) -> str:
        """Why commanding is off (for the IDLE announcement)."""
        if not self.up:
            return "autopilot link lost" if self.ever_seen else "no autopilot yet"
        if not self.armed:
            return "not armed"
        if not self.guided:
            return f"not GUIDED ({self.mode_name})"
        return self.stand_down

    def _hold(self, reason: str) -> None:
        if not self.stand_down:
            self.stand_down = reason

    def on_heartbeat(self, *, armed: bool, guided: bool, mode_name: str, now: float,
                     critical: bool = False) -> bool:
        """Take one heartbeat; True when the link (re)appears with it."""
        entered = guided and not self.guided and self.ever_seen
        self.armed = armed
        self.guided = guided
        self.mode_name = mode_name
        self.critical = critical
        if entered:  # a hand-over: fresh unless the fence made it (or still failing)
            self.stand_down = ""
            if self.fence_breach:
                self._hold(FENCE_GUIDED)
        if critical:
            self._hold(CRITICAL)
        self._last = now
        appeared = not self.up
        self.up = True
        self.ever_seen = True
        return appeared

    def on_fence(self, breached: bool) -> None:
        """Take FENCE_STATUS's ``breach_status`` (True: breached)."""
        self.fence_breach = breached
        if breached:
            self._hold(FENCE_BREACH)

    def check(self, now: float) -> bool:
        """True once when the heartbeat has been missing for longer than the timeout."""
        if self.up and now - self._last > self.timeout_s:
            self.up = False
            return True
        return False
