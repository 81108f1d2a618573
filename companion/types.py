"""Data types shared by estimation, guidance, the service and the simulator.

Frames and units (docs/conventions.md): local NED metres (north, east), angles in
radians clockwise from north, speeds in m/s. Plain frozen dataclasses: no behaviour
beyond small derived quantities, so algorithms stay in their own modules.

Settings are :func:`section` classes: frozen pydantic dataclasses, strict (unknown keys
and non-finite numbers are errors). Each declares its settings once (default, bounds,
description) and is at the same time a block of the field config
(:mod:`companion.config`) and the object the code runs with.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Literal, TypeVar, cast

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field, ValidationInfo, field_validator
from pydantic.dataclasses import dataclass as _pydantic_dataclass
from typing_extensions import dataclass_transform

FloatArray = NDArray[np.float64]

_T = TypeVar("_T")

#: Strict settings: unknown keys and NaN / infinity are errors.
STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


@dataclass_transform(frozen_default=True, field_specifiers=(Field,))
def section(cls: type[_T]) -> type[_T]:
    """Make ``cls`` a settings section: a frozen, slotted, strictly validated pydantic
    dataclass whose ``Field`` declarations are the single source of each setting's
    default, bounds and description (the field-config docs are generated from them)."""
    made = _pydantic_dataclass(frozen=True, slots=True, config=STRICT)
    return cast("type[_T]", made(cls))


def one_of(name: str, allowed: Sequence[str], what: str,
           fold: Callable[[str], str] | None = None) -> Any:
    """A section's validator of field ``name``: one of ``allowed`` (after ``fold``, which
    also gives the stored value), else "unknown ``what`` 'v' (one of ...)"."""

    def check(_cls: type, v: str) -> str:
        got = fold(v) if fold is not None else v
        if got not in allowed:
            raise ValueError(f"unknown {what} {v!r} (one of {', '.join(allowed)})")
        return got

    return field_validator(name)(classmethod(check))


def not_below(name: str, other: str) -> Any:
    """A section's validator of field ``name``: not below the (earlier declared) ``other``."""

    def check(_cls: type, v: float, info: ValidationInfo) -> float:
        low = info.data.get(other)
        if low is not None and v < low:
            raise ValueError(f"{name} must not be below {other}")
        return v

    return field_validator(name)(classmethod(check))


class Mode(str, Enum):
    """What a decision does (announced by STATUSTEXT): a ``str``, so comparisons with
    the plain strings and JSON output see ``"TRACK"`` etc."""

    TRACK = "TRACK"  # steering to maximise information on the target
    AVOID = "AVOID"  # a collision cone holds the velocity: the policy is avoiding
    COAST = "COAST"  # no track yet, or a stale one: flying on the prediction
    IDLE = "IDLE"  # nothing commanded

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, slots=True)
class VehicleLimits:
    """Bounds of model (1): ground speed, forward acceleration and bank angle."""

    speed_min: float
    speed_max: float
    accel_max: float
    bank_max: float  # rad

    def __post_init__(self) -> None:
        if not (0.0 < self.speed_min <= self.speed_max):
            raise ValueError("need 0 < speed_min <= speed_max")
        if not (self.accel_max > 0.0 and 0.0 < self.bank_max < math.pi / 2):
            raise ValueError("need accel_max > 0 and 0 < bank_max < 90 deg")


@section
class VehicleSection:
    """Bounds of the kinematic model (1). Every control is clamped to them before it is sent."""

    speed_min: float = Field(default=12.0, gt=0, description="m/s, lowest ground speed commanded.")
    speed_max: float = Field(default=30.0, gt=0, validate_default=True,
                             description="m/s, highest ground speed commanded (>= `speed_min`).")
    accel_max: float = Field(default=3.0, gt=0, description="m/s^2, largest forward acceleration "
                             "(also the largest speed ramp).")
    bank_max_deg: float = Field(default=35.0, gt=0, lt=90, description="deg, largest bank "
                                "commanded; keep it at or below ArduPlane's `ROLL_LIMIT_DEG`.")

    _ordered = not_below("speed_max", "speed_min")

    def limits(self) -> VehicleLimits:
        """The limits in the units the models use (bank in radians)."""
        return VehicleLimits(self.speed_min, self.speed_max, self.accel_max,
                             math.radians(self.bank_max_deg))


@dataclass(frozen=True, slots=True)
class UAVState:
    """UAV state of model (1): position, ground speed and course over ground."""

    north: float
    east: float
    speed: float
    course: float  # rad, clockwise from north

    @property
    def position(self) -> FloatArray:
        return np.array([self.north, self.east])

    @property
    def velocity(self) -> FloatArray:
        return self.speed * np.array([math.cos(self.course), math.sin(self.course)])


@dataclass(frozen=True, slots=True)
class Control:
    """One decision's control u = (a, phi): forward acceleration and bank angle."""

    accel: float  # m/s^2
    bank: float  # rad, positive = right wing down = turn right


@dataclass(frozen=True, slots=True)
class RadarMeasurement:
    """A range/bearing measurement (4)-(6) of the target relative to the UAV.

    ``range_std`` / ``bearing_std`` of 0 mean "unknown": the configured radar model
    (std proportional to range, eq. 6) is used instead. ``slant``: the range is the
    3-D (slant) range from the UAV to the target on the ground, not the horizontal
    one; the bearing is horizontal either way. ``height`` is the UAV's height above
    the target's ground at the measurement time, which the companion attaches from
    its own position (NaN: not known; a slant range then cannot be fused).
    """

    time: float  # s, autopilot clock
    range: float  # m
    bearing: float  # rad, clockwise from north, in (-pi, pi]
    range_std: float = 0.0
    bearing_std: float = 0.0
    target_id: int = 0
    slant: bool = False
    height: float = math.nan  # m, UAV above the target's ground (slant ranges)


#: The shapes a :class:`Zone` can have (:attr:`Zone.kind`).
ZoneKind = Literal["circle", "ellipse", "polygon"]


@dataclass(frozen=True, slots=True)
class Zone:
    """A danger zone around a no-fly zone: circle, ellipse or polygon, static or moving.

    For an ellipse ``r_nofly`` and ``r_danger`` are semi-major axes and
    ``minor_ratio`` the semi-minor / semi-major ratio; ``orientation`` is the major
    axis, clockwise from north. ``time`` is when (north, east) was observed.

    A polygon (``vertices``: (north, east) offsets from the centre, in order) is the
    no-fly boundary; ``r_nofly`` is its circumradius about the centre and the danger
    boundary is the polygon grown by ``r_danger - r_nofly``. With ``inclusion`` the
    polygon is a fence to stay inside: outside it is no-fly, and the danger band lies
    within ``r_danger - r_nofly`` inside its edge (:mod:`companion.zones.polygon`).
    """

    zone_id: int
    north: float
    east: float
    r_nofly: float
    r_danger: float
    vel_north: float = 0.0
    vel_east: float = 0.0
    minor_ratio: float = 1.0
    orientation: float = 0.0
    time: float = 0.0
    vertices: tuple[tuple[float, float], ...] | None = None
    inclusion: bool = False

    def centre_at(self, t: float) -> FloatArray:
        """Centre predicted at time ``t`` (constant velocity)."""
        dt = t - self.time
        return np.array([self.north + self.vel_north * dt, self.east + self.vel_east * dt])

    @property
    def velocity(self) -> FloatArray:
        return np.array([self.vel_north, self.vel_east])

    @property
    def kind(self) -> ZoneKind:
        """The zone's shape, named here once from its fields: ``vertices`` make a polygon,
        a minor ratio of 0 or 1 a circle, any other an ellipse.
        :data:`companion.zones.SHAPES` maps it to the class that owns that geometry."""
        if self.vertices is not None:
            return "polygon"
        if self.minor_ratio >= 1.0 - 1e-12 or self.minor_ratio <= 0.0:
            return "circle"
        return "ellipse"

    def outline(self) -> tuple[tuple[float, float], ...]:
        """A polygon's vertices, absolute (north, east) at the observation time; () for a
        circle or an ellipse."""
        if self.vertices is None:
            return ()
        return tuple((self.north + n, self.east + e) for n, e in self.vertices)


@dataclass(frozen=True, slots=True)
class TargetEstimate:
    """The Gaussian belief N(mean, cov) of the target state (n, e, vn, ve) at ``time``."""

    time: float
    mean: FloatArray
    cov: FloatArray
    stale: bool = False

    @property
    def position(self) -> FloatArray:
        return self.mean[:2]

    @property
    def velocity(self) -> FloatArray:
        return self.mean[2:]

    @property
    def position_std(self) -> float:
        """Root of the trace of the position covariance (an error radius, m)."""
        return float(math.sqrt(max(0.0, self.cov[0, 0] + self.cov[1, 1])))


@dataclass(frozen=True, slots=True)
class Decision:
    """What a policy decided for one cycle.

    ``mode`` is a :class:`Mode`; ``plan`` holds all H controls (rows a, phi) of
    which the first is applied; ``objective`` is the policy's achieved objective;
    ``threats`` are the ids of zones whose collision cone contains the UAV velocity.
    """

    control: Control
    mode: Mode
    objective: float
    plan: FloatArray
    threats: tuple[int, ...] = ()
    info_gain: float = 0.0
    solve_time: float = 0.0
    details: dict[str, float] = field(default_factory=dict)
