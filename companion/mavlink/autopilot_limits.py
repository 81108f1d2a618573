"""The autopilot's own limits, read at start (PARAM_REQUEST_READ), and the companion's
vehicle limits intersected with them before anything is commanded.

ArduPlane refuses an airspeed outside its minimum..maximum, caps every bank at its roll
limit and, with STALL_PREVENTION, at ``update_load_factor()``'s bank limit:
``acos((airspeed_min / airspeed)^2)``, at least 25 deg, so 25 deg at the minimum. The
names changed in Plane 4.5 (``ArduPlane/Parameters.cpp``, the ``ASCALAR`` entries of
``airspeed_min``, ``airspeed_max`` and ``roll_limit``; ``AP_FixedWing``'s ``roll_limit_cd``
became ``roll_limit`` in degrees): 4.1 to 4.4 serve ARSPD_FBW_MIN, ARSPD_FBW_MAX (m/s)
and LIM_ROLL_CD (centidegrees), 4.5+ AIRSPEED_MIN, AIRSPEED_MAX and ROLL_LIMIT_DEG. Both
generations are asked for; whichever answers in full is taken, the newer when both do.
An unknown name gets no answer, so a generation is no longer asked for once the other
is known. Until the answers arrive (at once from ArduPilot, before the first decision
in practice) the field limits apply; if they never do, the companion says so
(:attr:`AutopilotLimits.note`). A QuadPlane flying GUIDED as a VTOL (Q_ENABLE=1 and
Q_GUIDED_MODE=1) ignores roll setpoints once it reaches the guided waypoint: the
companion refuses it.

Read too, for the planner's lag model, not yet used for decisions: RLL2SRV_TCONST and
RLL2SRV_RMAX (``AP_RollController``), TECS_TIME_CONST (``AP_TECS``) and WP_LOITER_RAD
(the radius ArduPlane loiters at after a DO_REPOSITION), with ArduPlane's defaults
(:data:`RESPONSE_DEFAULTS`) until they are known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Final

from companion.maths.models import VehicleLimits

__all__ = ["FENCE_PARAMS", "GENERATIONS", "LIMIT_PARAMS", "QUADPLANE_PARAMS",
           "RESPONSE_DEFAULTS", "AutopilotLimits", "Generation", "load_factor_bank_cap"]


@dataclass(frozen=True, slots=True)
class Generation:
    """One generation's names of the three limits, and the roll limit's unit (deg per
    unit: 0.01 for centidegrees)."""

    label: str
    airspeed_min: str
    airspeed_max: str
    roll_limit: str
    roll_scale: float

    @property
    def names(self) -> tuple[str, str, str]:
        return self.airspeed_min, self.airspeed_max, self.roll_limit


#: The newer first: it is preferred when both answer.
GENERATIONS: Final = (
    Generation("4.5+", "AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG", 1.0),
    Generation("4.1-4.4", "ARSPD_FBW_MIN", "ARSPD_FBW_MAX", "LIM_ROLL_CD", 0.01),
)
#: Parameters that must be known before the autopilot's limits apply: one generation's
#: three names, and STALL_PREVENTION (the same name in every version).
LIMIT_PARAMS: Final = (*(n for g in GENERATIONS for n in g.names), "STALL_PREVENTION")
#: Read too; Q_GUIDED_MODE exists only on a QuadPlane (no answer otherwise).
QUADPLANE_PARAMS: Final = ("Q_ENABLE", "Q_GUIDED_MODE")
#: The circle fence about home (AC_Fence: FENCE_TYPE bit AC_FENCE_TYPE_CIRCLE = 2), a
#: boundary every policy keeps inside; optional (no fence: nothing to keep inside).
FENCE_PARAMS: Final = ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_RADIUS")
#: The aircraft's response, with ArduPlane's defaults: RLL2SRV_TCONST 0.5 s and
#: RLL2SRV_RMAX 0 deg/s (no rate limit; ``AP_RollController::var_info``),
#: TECS_TIME_CONST 5 s (``AP_TECS::var_info``), WP_LOITER_RAD 60 m
#: (``ArduPlane/Parameters.cpp``, ``loiter_radius``).
RESPONSE_DEFAULTS: Final[dict[str, float]] = {
    "RLL2SRV_TCONST": 0.5, "RLL2SRV_RMAX": 0.0, "TECS_TIME_CONST": 5.0,
    "WP_LOITER_RAD": 60.0}
_ALL: Final = (*LIMIT_PARAMS, *QUADPLANE_PARAMS, *FENCE_PARAMS, *RESPONSE_DEFAULTS)
FENCE_TYPE_CIRCLE = 2
STALL_MIN_BANK = math.radians(25.0)
REQUEST_EVERY_S = 1.0
MAX_REQUESTS = 10  # per name: a firmware without it never answers
#: The decision-log note when the requests ran out with the limits unknown.
UNKNOWN_NOTE: Final = "autopilot limits unknown: flying the field limits"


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
        self._unknown_told = False
        self._applied_last: tuple[float, float, float, bool] | None = None
        #: What was last applied (or that nothing could be), for the decision log.
        self.note = ""

    # -- which generation -------------------------------------------------------------

    @property
    def generation(self) -> Generation | None:
        """The generation whose three names all answered (the newer first), else None."""
        for gen in GENERATIONS:
            if all(n in self.values for n in gen.names):
                return gen
        return None

    def missing(self) -> list[str]:
        names = [n for n in _ALL if n not in self.values]
        if self.values.get("Q_ENABLE", 1.0) == 0.0 and "Q_GUIDED_MODE" in names:
            names.remove("Q_GUIDED_MODE")  # no QuadPlane: it does not exist
        if self.generation is not None:  # the other generation's names do not exist
            for gen in GENERATIONS:
                if not any(n in self.values for n in gen.names):
                    names = [n for n in names if n not in gen.names]
        return names

    @property
    def complete(self) -> bool:
        return self.generation is not None and "STALL_PREVENTION" in self.values

    def due(self, now: float) -> list[str]:
        """The names to ask for now (every :data:`REQUEST_EVERY_S` while any is missing)."""
        names = self.missing()
        if not names or now - self._asked_at < REQUEST_EVERY_S or self.requests >= MAX_REQUESTS:
            return []
        self._asked_at = now
        self.requests += 1
        return names

    def gave_up(self, now: float) -> bool:
        """True once: the last request had its time to be answered, and the limits are
        still unknown (the field limits stay in force)."""
        if (self._unknown_told or self.complete or self.requests < MAX_REQUESTS
                or now - self._asked_at < REQUEST_EVERY_S):
            return False
        self._unknown_told = True
        self.note = UNKNOWN_NOTE
        return True

    def on_value(self, name: str, value: float) -> bool:
        """Take a PARAM_VALUE; True when it is one of ours and new or changed."""
        if name not in _ALL or not math.isfinite(value):
            return False
        changed = self.values.get(name) != value
        self.values[name] = float(value)
        return changed

    # -- the limits -------------------------------------------------------------------

    def _limit(self, which: str) -> float | None:
        gen = self.generation
        if gen is None:
            return None
        value = self.values[getattr(gen, which)]
        return value * gen.roll_scale if which == "roll_limit" else value

    @property
    def airspeed_min(self) -> float | None:
        """The minimum airspeed (m/s), from whichever generation answered."""
        return self._limit("airspeed_min")

    @property
    def airspeed_max(self) -> float | None:
        """The maximum airspeed (m/s)."""
        return self._limit("airspeed_max")

    @property
    def roll_limit_deg(self) -> float | None:
        """The roll limit (deg; LIM_ROLL_CD's centidegrees converted)."""
        return self._limit("roll_limit")

    def applied(self) -> tuple[float, float, float, bool] | None:
        """(airspeed min, max, roll limit deg, stall prevention) once complete."""
        lo, hi, roll = self.airspeed_min, self.airspeed_max, self.roll_limit_deg
        if not self.complete or lo is None or hi is None or roll is None:
            return None
        return lo, hi, roll, bool(self.values["STALL_PREVENTION"])

    def newly_applied(self) -> bool:
        """True when the applied limits are complete and new or changed since the last
        call (then :attr:`note` says what they are)."""
        got = self.applied()
        if got is None or got == self._applied_last:
            return False
        self._applied_last = got
        self.note = self.describe()
        return True

    def describe(self) -> str:
        """The limits applied and the names they came from (the service log's and the
        decision log's words); "" while incomplete."""
        got, gen = self.applied(), self.generation
        if got is None or gen is None:
            return ""
        lo, hi, roll, stall = got
        return (f"autopilot limits applied: airspeed {lo:g}-{hi:g} m/s ({gen.airspeed_min}, "
                f"{gen.airspeed_max}), roll {roll:g} deg ({gen.roll_limit}), stall "
                f"prevention {'on' if stall else 'off'} (STALL_PREVENTION); "
                f"ArduPlane {gen.label} names")

    def short(self) -> str:
        """The same in a STATUSTEXT's 50 characters."""
        got, gen = self.applied(), self.generation
        if got is None or gen is None:
            return ""
        lo, hi, roll, stall = got
        return f"AP limits {lo:g}-{hi:g}m/s {roll:g}deg{' SP' if stall else ''} ({gen.label})"

    # -- the response (for the planner's lag model) -----------------------------------

    def response(self, name: str) -> float:
        """A response parameter of :data:`RESPONSE_DEFAULTS`: the autopilot's value once
        it answered, else ArduPlane's default."""
        return self.values.get(name, RESPONSE_DEFAULTS[name])

    @property
    def roll_time_constant_s(self) -> float:
        """RLL2SRV_TCONST (s): the roll loop's first-order time constant."""
        return self.response("RLL2SRV_TCONST")

    @property
    def roll_rate_max_dps(self) -> float:
        """RLL2SRV_RMAX (deg/s): the roll rate limit, 0 for none."""
        return self.response("RLL2SRV_RMAX")

    @property
    def tecs_time_constant_s(self) -> float:
        """TECS_TIME_CONST (s): the speed and height loop's time constant."""
        return self.response("TECS_TIME_CONST")

    @property
    def loiter_radius_m(self) -> float:
        """WP_LOITER_RAD (m; its magnitude, the sign is the direction)."""
        return abs(self.response("WP_LOITER_RAD"))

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
        """``airspeed`` within the autopilot's minimum..maximum, as far as they are known."""
        lo, hi = self.airspeed_min, self.airspeed_max
        lo = -math.inf if lo is None else lo
        hi = math.inf if hi is None else hi
        return min(max(airspeed, lo), hi) if lo <= hi else airspeed

    def intersect(self, lim: VehicleLimits) -> VehicleLimits:
        """``lim`` within the autopilot's limits (``lim`` itself until they are known)."""
        got = self.applied()
        if got is None:
            return lim
        ap_lo, ap_hi, roll_deg, stall = got
        lo = max(lim.speed_min, ap_lo)
        hi = min(lim.speed_max, ap_hi)
        if hi < lo:  # disjoint: the autopilot's range wins (it refuses anything else)
            lo, hi = ap_lo, ap_hi
        bank = min(lim.bank_max, math.radians(roll_deg))
        if stall:
            bank = min(bank, load_factor_bank_cap(lo, ap_lo))
        return replace(lim, speed_min=lo, speed_max=hi, bank_max=bank)
