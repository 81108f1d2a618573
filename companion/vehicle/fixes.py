"""What the decision step fuses: a :data:`Fix`, a radar measurement or a position fix.

The port's sensor data types (:meth:`~companion.vehicle.port.Sensors.take_radar` returns
them): :class:`~companion.vehicle.radar.RadarFix` (a radar measurement with the UAV
state at its time) and :class:`PositionFix` (the target's own position, from a GPS
beacon: :mod:`companion.vehicle.beacon`).
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.types import FloatArray
from companion.vehicle.radar import RadarFix

__all__ = ["Fix", "PositionFix", "merge_fixes"]


@dataclass(frozen=True, slots=True)
class PositionFix:
    """A target position (n, e) with its covariance, stamped ``t_us`` on the autopilot clock."""

    t_us: int
    position: FloatArray
    cov: FloatArray


#: What the decision step fuses: a radar measurement or a beacon fix.
Fix = RadarFix | PositionFix


def merge_fixes(radar: list[RadarFix], beacon: list[PositionFix]) -> list[Fix]:
    """Radar fixes and beacon fixes in one time order (ties: radar first), so the one
    filter sees them as they were taken."""
    out: list[Fix] = [*radar, *beacon]
    if beacon:
        out.sort(key=lambda f: (f.t_us, isinstance(f, PositionFix)))
    return out
