"""The local NED origin: configured, else the autopilot's home, else the first position."""

from __future__ import annotations

import logging

from companion.frames import LocalFrame

log = logging.getLogger(__name__)

__all__ = ["OriginResolver"]


def _checked(lat: float, lon: float, alt: float, reason: str) -> LocalFrame:
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(reason)
    return LocalFrame(lat, lon, alt)


class OriginResolver:
    """Chooses the origin once; it never changes during a run (the belief lives in it).

    After the link appears, the home position is awaited for ``wait_s`` before falling
    back to the first reported position.
    """

    def __init__(self, configured: LocalFrame | None, wait_s: float) -> None:
        self.frame = configured
        self._wait = wait_s
        self._since: float | None = None

    def start(self, now: float) -> None:
        if self._since is None:
            self._since = now

    def on_home(self, lat: float, lon: float, alt: float) -> bool:
        """Take the home position (degrees, m AMSL); True when it became the origin."""
        if self.frame is not None:
            return False
        self.frame = _checked(lat, lon, alt, "home_bad_position")
        log.info("local origin from the home position: %.7f %.7f %.1f m", lat, lon, alt)
        return True

    def on_position(self, lat: float, lon: float, alt: float, now: float) -> LocalFrame | None:
        """Take a reported position; the origin (None while still waiting for home)."""
        if self.frame is None and self._since is not None and now - self._since >= self._wait:
            self.frame = _checked(lat, lon, alt, "position out of range")
            log.info("local origin from the first position: %.7f %.7f %.1f m", lat, lon, alt)
        return self.frame
