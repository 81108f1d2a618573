"""Autopilot presence, arming and mode, from its heartbeat (decoded by the port)."""

from __future__ import annotations

import math

__all__ = ["AutopilotWatch"]


class AutopilotWatch:
    """Whether the companion may command: the autopilot is heard, armed and in GUIDED."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.up = False
        self.ever_seen = False
        self.armed = False
        self.guided = False
        self.mode_name = "unknown"
        self._last = -math.inf

    @property
    def guided_armed(self) -> bool:
        return self.armed and self.guided

    @property
    def may_command(self) -> bool:
        return self.up and self.guided_armed

    def why_not(self) -> str:
        """Why commanding is off (for the IDLE announcement)."""
        if not self.up:
            return "autopilot link lost" if self.ever_seen else "no autopilot yet"
        if not self.armed:
            return "not armed"
        return f"not GUIDED ({self.mode_name})"

    def on_heartbeat(self, *, armed: bool, guided: bool, mode_name: str, now: float) -> bool:
        """Take one heartbeat; True when the link (re)appears with it."""
        self.armed = armed
        self.guided = guided
        self.mode_name = mode_name
        self._last = now
        appeared = not self.up
        self.up = True
        self.ever_seen = True
        return appeared

    def check(self, now: float) -> bool:
        """True once when the heartbeat has been missing for longer than the timeout."""
        if self.up and now - self._last > self.timeout_s:
            self.up = False
            return True
        return False
