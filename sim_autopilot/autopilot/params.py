"""The simulated ArduPlane's parameters: ArduPlane's names, types and defaults.

One declaration per parameter (:data:`PARAMETERS`), read from ArduPilot's source:
``ArduPlane/Parameters.cpp`` (names, via ``ASCALAR`` / ``GSCALAR``), ``ArduPlane/config.h``
(defaults: ``AIRSPEED_FBW_MIN`` 9, ``AIRSPEED_FBW_MAX`` 22, ``AIRSPEED_CRUISE`` 12,
``ROLL_LIMIT_DEG`` 45, ``LOITER_RADIUS_DEFAULT`` 60), ``libraries/AP_Vehicle/AP_FixedWing.h``
(types: ``AP_Int16 airspeed_min``, ``AP_Float roll_limit`` ...), ``libraries/AC_Fence/AC_Fence.cpp``
(the ``FENCE_`` group and its defaults; Plane's ``FENCE_TYPE`` default is the polygon fence
only) and ``ArduPlane/quadplane.cpp`` (``Q_ENABLE``; the rest of the ``Q_`` group only
exists once it is set, as ``AP_PARAM_FLAG_ENABLE`` hides it). Names are the current ones
(ArduPlane 4.5 and later): the older ``ARSPD_FBW_MIN`` / ``ARSPD_FBW_MAX`` / ``LIM_ROLL_CD``
do not exist, so a ``PARAM_REQUEST_READ`` of them gets no answer, as on the real firmware.

The roll and speed tuning (``RLL2SRV_TCONST``, ``RLL2SRV_RMAX`` from
``libraries/APM_Control/AP_RollController.cpp``, group ``RLL2SRV_`` in Parameters.cpp;
``TECS_TIME_CONST``, ``TECS_CLMB_MAX``, ``TECS_SINK_MIN`` from
``libraries/AP_TECS/AP_TECS.cpp``) drives the airframe of a scenario with
``uav.response: arduplane`` (:mod:`sim_autopilot.vehicle.kinematic`); ArduPlane's default
RLL2SRV_RMAX is 0, no roll-rate limit.

``SIM_*`` parameters are the simulator's own (as ArduPilot SITL has ``SIM_`` parameters):
the airframe's roll lag and acceleration limit, and ``SIM_GUIDED_SLEW``, which plays a
firmware built without ``AP_PLANE_OFFBOARD_GUIDED_SLEW_ENABLED`` (1 MB boards), where
``MAV_CMD_GUIDED_CHANGE_SPEED`` / ``_ALTITUDE`` / ``_HEADING`` are UNSUPPORTED.

A scenario's ``autopilot_params: {NAME: value}`` overrides the defaults
(:func:`validate_overrides`: unknown names and out-of-range values are errors).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

from companion.mavlink.messages import f32

# MAV_PARAM_TYPE (common.xml), as ArduPilot maps its AP_Param types onto them.
PARAM_TYPE_INT8 = 2
PARAM_TYPE_INT16 = 4
PARAM_TYPE_INT32 = 6
PARAM_TYPE_REAL32 = 9
_INT_RANGES = {
    PARAM_TYPE_INT8: (-128, 127),
    PARAM_TYPE_INT16: (-32768, 32767),
    PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}

#: Older names and what ArduPlane calls them now (for the error message only).
RENAMED = {
    "ARSPD_FBW_MIN": "AIRSPEED_MIN",
    "ARSPD_FBW_MAX": "AIRSPEED_MAX",
    "TRIM_ARSPD_CM": "AIRSPEED_CRUISE",
    "LIM_ROLL_CD": "ROLL_LIMIT_DEG",
    "ALT_HOLD_RTL": "RTL_ALTITUDE",
    "MIN_GNDSPD_CM": "MIN_GROUNDSPEED",
}

# FENCE_TYPE bits (AC_Fence.h AC_FENCE_TYPE_*).
FENCE_TYPE_ALT_MAX = 1
FENCE_TYPE_CIRCLE = 2
FENCE_TYPE_POLYGON = 4
FENCE_TYPE_ALT_MIN = 8

# FENCE_ACTION values (AC_Fence.h ``enum class Action``; Plane documents 0, 1, 6, 7, 8).
FENCE_ACTION_REPORT_ONLY = 0
FENCE_ACTION_RTL = 1
FENCE_ACTION_GUIDED = 6
FENCE_ACTION_GUIDED_THR_PASS = 7
FENCE_ACTION_AUTOLAND_OR_RTL = 8


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: name, wire type, default, unit, description and valid values."""

    name: str
    type: int
    default: float
    unit: str
    doc: str
    low: float = -math.inf
    high: float = math.inf
    values: tuple[float, ...] = ()

    def check(self, value: float) -> str | None:
        """Why ``value`` is not valid for this parameter (None if it is)."""
        if not math.isfinite(value):
            return "must be a finite number"
        if self.type != PARAM_TYPE_REAL32:
            lo, hi = _INT_RANGES[self.type]
            if value != int(value):
                return "must be an integer"
            if not lo <= value <= hi:
                return f"must lie within {lo}..{hi}"
        if self.values and value not in self.values:
            return "must be one of " + ", ".join(f"{v:g}" for v in self.values)
        if not self.low <= value <= self.high:
            return f"must lie within {self.low:g}..{self.high:g}"
        return None


_I8, _I16, _I32, _F = PARAM_TYPE_INT8, PARAM_TYPE_INT16, PARAM_TYPE_INT32, PARAM_TYPE_REAL32

#: Every parameter the simulated ArduPlane has, in the order PARAM_REQUEST_LIST sends them.
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("SYSID_THISMAV", _I16, 1, "", "MAVLink system id of this vehicle", 1, 255),
    ParamSpec("ROLL_LIMIT_DEG", _F, 45, "deg",
              "Maximum bank in stabilised and autonomous modes (forced roll included)", 0, 90),
    ParamSpec("AIRSPEED_MIN", _I16, 9, "m/s",
              "Minimum airspeed demand; GUIDED_CHANGE_SPEED below it FAILS; the stall "
              "prevention's load-factor reference", 5, 100),
    ParamSpec("AIRSPEED_MAX", _I16, 22, "m/s",
              "Maximum airspeed demand; GUIDED_CHANGE_SPEED above it FAILS", 5, 100),
    ParamSpec("AIRSPEED_CRUISE", _F, 12, "m/s",
              "Airspeed demand when nothing else asks for one (every mode change resets to it)",
              0.1, 100),
    ParamSpec("MIN_GROUNDSPEED", _F, 0, "m/s",
              "Minimum ground speed (DO_CHANGE_SPEED with a ground speed sets it)", 0, 100),
    ParamSpec("STALL_PREVENTION", _I8, 1, "",
              "Cap the bank by the aerodynamic load factor at low airspeed "
              "(Plane::update_load_factor)", values=(0, 1)),
    ParamSpec("WP_LOITER_RAD", _I16, 60, "m",
              "Loiter radius of GUIDED's fallback, LOITER and RTL; negative = counter-clockwise",
              -32767, 32767),
    ParamSpec("RTL_ALTITUDE", _F, 100, "m", "RTL altitude above home", -1, 32767),
    ParamSpec("RTL_RADIUS", _I16, 0, "m", "RTL loiter radius (0 = WP_LOITER_RAD)",
              -32767, 32767),
    ParamSpec("FENCE_ENABLE", _I8, 0, "", "Fence enabled", values=(0, 1)),
    ParamSpec("FENCE_TYPE", _I8, FENCE_TYPE_POLYGON, "",
              "Fence types, a bitmask: 1 max altitude, 2 circle about home, "
              "4 inclusion/exclusion circles and polygons, 8 min altitude", 0, 15),
    ParamSpec("FENCE_ACTION", _I8, FENCE_ACTION_RTL, "",
              "Action on a breach: 0 report only, 1 RTL, 6 GUIDED to the return point, "
              "7 GUIDED with throttle pass-through, 8 AUTOLAND if possible else RTL",
              values=(0, 1, 6, 7, 8)),
    ParamSpec("FENCE_ALT_MAX", _F, 100, "m", "Maximum altitude above home", 10, 1000),
    ParamSpec("FENCE_ALT_MIN", _F, -10, "m", "Minimum altitude above home", -100, 100),
    ParamSpec("FENCE_RADIUS", _F, 300, "m", "Radius of the circle fence about home", 30, 10000),
    ParamSpec("FENCE_MARGIN", _F, 2, "m", "Distance to keep from the fence", 1, 10),
    ParamSpec("FENCE_RET_RALLY", _I8, 0, "",
              "Return to the fence return point (0) or the nearest rally point / home (1)",
              values=(0, 1)),
    ParamSpec("FENCE_RET_ALT", _I16, 0, "m",
              "Altitude of the fence return (0 = half way between the safe minimum and "
              "maximum)", 0, 32767),
    ParamSpec("Q_ENABLE", _I8, 0, "",
              "QuadPlane enabled (the other Q_ parameters exist only when it is set)",
              values=(0, 1, 2)),
    ParamSpec("Q_GUIDED_MODE", _I8, 0, "",
              "QuadPlane: finish GUIDED with a VTOL hover at the waypoint, where forced roll "
              "no longer acts", values=(0, 1)),
    ParamSpec("RLL2SRV_TCONST", _F, 0.5, "s",
              "Roll time constant: the demanded roll rate is the bank error over it "
              "(AP_RollController::get_servo_out; floored at 0.05)", 0.05, 10),
    ParamSpec("RLL2SRV_RMAX", _I16, 0, "deg/s",
              "Maximum roll rate the roll controller demands (0 = no limit)", 0, 180),
    ParamSpec("TECS_TIME_CONST", _F, 5, "s",
              "TECS time constant: how fast the energy errors (speed, height) are removed",
              0.1, 20),
    ParamSpec("TECS_CLMB_MAX", _F, 5, "m/s",
              "Maximum climb rate; half its energy rate bounds the airspeed demand's rise "
              "(AP_TECS::_update_speed_demand)", 0.1, 20),
    ParamSpec("TECS_SINK_MIN", _F, 2, "m/s",
              "Sink rate at minimum throttle; half its energy rate bounds the airspeed "
              "demand's fall", 0.1, 10),
    ParamSpec("SIM_ROLL_TC", _F, 0, "s",
              "Simulator: first-order roll lag of the airframe (uav.response: ideal only)",
              0, 10),
    ParamSpec("SIM_ACCEL_MAX", _F, 1000, "m/s/s",
              "Simulator: airspeed ramp of demands that carry no rate (cruise resets, "
              "DO_CHANGE_SPEED); the airframe's own limit applies on top", 0.01, 1000),
    ParamSpec("SIM_GUIDED_SLEW", _I8, 1, "",
              "Simulator: 1 = firmware with AP_PLANE_OFFBOARD_GUIDED_SLEW_ENABLED; 0 = "
              "without (GUIDED_CHANGE_SPEED / _ALTITUDE / _HEADING answer UNSUPPORTED)",
              values=(0, 1)),
)
SPECS: dict[str, ParamSpec] = {s.name: s for s in PARAMETERS}
#: Parameters that exist only while their group's enable parameter is set (AP_PARAM_FLAG_ENABLE).
_ENABLED_BY = {"Q_GUIDED_MODE": "Q_ENABLE"}


class ParamError(ValueError):
    """A bad parameter override; ``name`` is the parameter (for the error's dotted key)."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(message)
        self.param_name = name


def validate_overrides(overrides: Mapping[str, float]) -> dict[str, float]:
    """Check scenario overrides; raises :class:`ParamError` naming the first bad one."""
    out: dict[str, float] = {}
    for name, raw in overrides.items():
        spec = SPECS.get(name)
        if spec is None:
            hint = f" (ArduPlane now calls it {RENAMED[name]})" if name in RENAMED else ""
            raise ParamError(name, f"unknown ArduPlane parameter{hint}")
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise ParamError(name, "must be a number")
        why = spec.check(float(raw))
        if why is not None:
            raise ParamError(name, why)
        out[name] = float(raw)
    lo = out.get("AIRSPEED_MIN", SPECS["AIRSPEED_MIN"].default)
    hi = out.get("AIRSPEED_MAX", SPECS["AIRSPEED_MAX"].default)
    if lo > hi:
        name = "AIRSPEED_MIN" if "AIRSPEED_MIN" in out else "AIRSPEED_MAX"
        raise ParamError(name, "AIRSPEED_MIN must not exceed AIRSPEED_MAX")
    return out


@dataclass(slots=True)
class Param:
    """A parameter as the wire carries it: its value is always a float32."""

    name: str
    value: float
    type: int = PARAM_TYPE_REAL32


class ParamTable:
    """The live parameter set; values held as float32, like the wire and AP_Param."""

    def __init__(self, params: Iterable[Param]) -> None:
        self._params = {p.name: Param(p.name, f32(p.value), p.type) for p in params}
        self._order = list(self._params)

    def __len__(self) -> int:
        return len(self._order)

    def __contains__(self, name: object) -> bool:
        return name in self._params

    def __iter__(self) -> Iterator[Param]:
        return (self._params[n] for n in self._order)

    def get(self, name: str) -> Param | None:
        return self._params.get(name)

    def value(self, name: str, default: float = 0.0) -> float:
        """The value of ``name`` (``default`` if there is no such parameter)."""
        param = self._params.get(name)
        return default if param is None else param.value

    def by_index(self, index: int) -> Param | None:
        return self._params[self._order[index]] if 0 <= index < len(self._order) else None

    def index(self, name: str) -> int:
        return self._order.index(name)

    def set(self, name: str, value: float) -> Param | None:
        """Set ``name``; None if there is no such parameter (ArduPilot then ignores it).

        As ``AP_Param`` does, an integer parameter takes the value rounded and saturated
        to its type's range; no other range check is made (the firmware makes none)."""
        param = self._params.get(name)
        if param is None or not math.isfinite(value):
            return None
        if param.type in _INT_RANGES:
            lo, hi = _INT_RANGES[param.type]
            value = float(min(max(round(value), lo), hi))
        param.value = f32(value)
        return param


def autopilot_params(
    overrides: Mapping[str, float] | None = None, **sim_defaults: float
) -> ParamTable:
    """The parameter table with ArduPlane's defaults, ``sim_defaults`` (keyword
    arguments replacing declared defaults, e.g. ``SYSID_THISMAV=3``) and then the
    (validated) ``overrides`` applied."""
    values = {s.name: float(s.default) for s in PARAMETERS}
    for name, value in sim_defaults.items():
        if name not in SPECS:
            raise KeyError(name)
        values[name] = float(value)
    values.update(validate_overrides(overrides or {}))
    visible = [
        s for s in PARAMETERS
        if s.name not in _ENABLED_BY or values[_ENABLED_BY[s.name]] != 0.0
    ]
    return ParamTable(Param(s.name, values[s.name], s.type) for s in visible)
