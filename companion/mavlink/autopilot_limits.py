"""The autopilot's own limits, read at start (PARAM_REQUEST_READ), and the companion's
vehicle limits intersected with them before anything is commanded.

ArduPlane refuses a GUIDED_CHANGE_SPEED outside AIRSPEED_MIN..AIRSPEED_MAX, caps every
bank at ROLL_LIMIT_DEG and, with STALL_PREVENTION, at ``update_load_factor()``'s bank
limit: ``acos((AIRSPEED_MIN / airspeed)^2)``, at least 25 deg, so 25 deg at
AIRSPEED_MIN. The planner gets the intersection, with the stall cap at the slowest
speed it may fly. Until the answers arrive (at once from ArduPilot, before the first
decision in practice) the field limits apply. A QuadPlane flying GUIDED as a VTOL
(Q_ENABLE=1 and Q_GUIDED_MODE=1) ignores roll setpoints once it reaches the guided
waypoint: the companion refuses it.
"""

from __future__ import annotations

import math
from dataclasses import replace

from companion.maths.models import VehicleLimits

__all__ = ["FENCE_PARAMS", "LIMIT_PARAMS", "QUADPLANE_PARAMS", "AutopilotLimits",
           "load_factor_bank_cap"]

#: Parameters that must be known before commanding (ArduPlane 4.5+ names).
LIMIT_PARAMS = ("AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG", "STALL_PREVENTION")
#: Read too; Q_GUIDED_MODE exists only on a QuadPlane (no answer otherwise).
QUADPLANE_PARAMS = ("Q_ENABLE", "Q_GUIDED_MODE")
#: The circle fence about home (AC_Fence: FENCE_TYPE bit AC_FENCE_TYPE_CIRCLE = 2), a
#: boundary every policy keeps inside; optional (no fence: nothing to keep inside).
FENCE_PARAMS = ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_RADIUS")
FENCE_TYPE_CIRCLE = 2
STALL_MIN_BANK = math.radians(25.0)
REQUEST_EVERY_S = 1.0
MAX_REQUESTS = 10  # per name: a firmware without it never answers


def load_factor_bank_cap(airspeed: float, airspeed_min: float) -> float:
    """``Plane::update_load_factor()``'s bank limit at ``airspeed`` (rad)."""
    load = airspeed / max(airspeed_min, 1.0)
    if load <= 1.0:
        return STALL_MIN_BANK
    return max(math.acos(min(1.0, (1.0 / load) ** 2)), STALL_MIN_BANK)


class AutopilotLimits:
    """What the autopilot said of its limits, and what follows for the companion."""

    def __init__(self) -> None:
        self.values: dict[str, float] = {}
        self.requests = 0
        self._asked_at = -math.inf

    def missing(self) -> list[str]:
        names = [n for n in (*LIMIT_PARAMS, *QUADPLANE_PARAMS, *FENCE_PARAMS)
                 if n not in self.values]
        if self.values.get("Q_ENABLE", 1.0) == 0.0 and "Q_GUIDED_MODE" in names:
            names.remove("Q_GUIDED_MODE")  # no QuadPlane: it does not exist
        return names

    @property
    def complete(self) -> bool:
        return all(n in self.values for n in LIMIT_PARAMS)

    def due(self, now: float) -> list[str]:
        """The names to ask for now (every :data:`REQUEST_EVERY_S` while any is missing)."""
        names = self.missing()
        if not names or now - self._asked_at < REQUEST_EVERY_S or self.requests >= MAX_REQUESTS:
            return []
        self._asked_at = now
        self.requests += 1
        return names

    def on_value(self, name: str, value: float) -> bool:
        """Take a PARAM_VALUE; True when it is one of ours and new or changed."""
        if name not in (*LIMIT_PARAMS, *QUADPLANE_PARAMS, *FENCE_PARAMS) or \
                not math.isfinite(value):
            return False
        changed = self.values.get(name) != value
        self.values[name] = float(value)
        return changed

    @property
    def fence_radius(self) -> float | None:
        """FENCE_RADIUS (m) while the circle fence about home is on, else None.

        ``AC_Fence::check_fence_circle()`` breaches beyond it whenever FENCE_ENABLE is set
        and FENCE_TYPE has the circle bit (Plane's default FENCE_TYPE is the polygon only).
        """
        v = self.values
        circle = int(v.get("FENCE_TYPE", 0.0)) & FENCE_TYPE_CIRCLE
        if v.get("FENCE_ENABLE", 0.0) != 1.0 or not circle:
            return None
        radius = v.get("FENCE_RADIUS", 0.0)
        return radius if radius > 0.0 else None

    @property
    def refusal(self) -> str:
        """Why the companion must not fly this vehicle ("" if it may)."""
        if self.values.get("Q_ENABLE") == 1.0 and self.values.get("Q_GUIDED_MODE") == 1.0:
            return "QuadPlane Q_GUIDED_MODE=1: not commanding"
        return ""

    def clamp_airspeed(self, airspeed: float) -> float:
        """``airspeed`` within AIRSPEED_MIN..AIRSPEED_MAX, as far as they are known."""
        lo = self.values.get("AIRSPEED_MIN", -math.inf)
        hi = self.values.get("AIRSPEED_MAX", math.inf)
        return min(max(airspeed, lo), hi) if lo <= hi else airspeed

    def intersect(self, lim: VehicleLimits) -> VehicleLimits:
        """``lim`` within the autopilot's limits (``lim`` itself until they are known)."""
        if not self.complete:
            return lim
        v = self.values
        lo = max(lim.speed_min, v["AIRSPEED_MIN"])
        hi = min(lim.speed_max, v["AIRSPEED_MAX"])
        if hi < lo:  # disjoint: the autopilot's range wins (it refuses anything else)
            lo, hi = v["AIRSPEED_MIN"], v["AIRSPEED_MAX"]
        bank = min(lim.bank_max, math.radians(v["ROLL_LIMIT_DEG"]))
        if v["STALL_PREVENTION"]:
            bank = min(bank, load_factor_bank_cap(lo, v["AIRSPEED_MIN"]))
        return replace(lim, speed_min=lo, speed_max=hi, bank_max=bank)
