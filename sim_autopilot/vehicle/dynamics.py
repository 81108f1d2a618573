"""The vehicle-model interface: what the world, the airframe and the wire read of the
aircraft, and what they command. A model is one subclass of :class:`VehicleDynamics`,
built by :meth:`VehicleDynamics.from_setup` and listed in
:data:`sim_autopilot.vehicle.DYNAMICS` under its ``uav.dynamics`` name.

:class:`ArduPlaneTuning` is ArduPlane's roll and TECS tuning as a model uses it; it is
read from a parameter lookup, so this package knows neither the scenario nor the
parameter table.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from companion.frames import LocalFrame
from companion.types import UAVState, VehicleLimits

#: ``AP_RollController::get_servo_out()`` never divides by less than this time constant.
MIN_ROLL_TCONST = 0.05


@dataclass(frozen=True, slots=True)
class ArduPlaneTuning:
    """ArduPlane's roll and TECS tuning, as the airframe response uses it (SI units)."""

    roll_tc: float  # s, RLL2SRV_TCONST
    roll_rate_max: float  # rad/s, RLL2SRV_RMAX (inf = no limit)
    tecs_tc: float  # s, TECS_TIME_CONST
    climb_max: float  # m/s, TECS_CLMB_MAX
    sink_min: float  # m/s, TECS_SINK_MIN

    @classmethod
    def from_params(cls, value: Callable[[str], float]) -> ArduPlaneTuning:
        """From a parameter lookup (``ParamTable.value``)."""
        rmax = value("RLL2SRV_RMAX")
        return cls(roll_tc=max(value("RLL2SRV_TCONST"), MIN_ROLL_TCONST),
                   roll_rate_max=math.radians(rmax) if rmax > 0.0 else math.inf,
                   tecs_tc=max(value("TECS_TIME_CONST"), 0.1),  # AP_TECS::timeConstant()
                   climb_max=value("TECS_CLMB_MAX"), sink_min=value("TECS_SINK_MIN"))


@dataclass(frozen=True, slots=True)
class VehicleSetup:
    """What a model is built from: the start state and limits, and the scenario's ``uav``
    section as the world resolved it (``tuning`` from ArduPlane's parameters with the
    scenario's overrides; ``response`` is ``uav.response``)."""

    start: UAVState
    limits: VehicleLimits
    frame: LocalFrame
    altitude_m: float
    airframe: str
    wind: tuple[float, float]  # m/s north, east at the start
    roll_time_constant: float  # s, SIM_ROLL_TC
    tuning: ArduPlaneTuning
    response: Literal["ideal", "arduplane"]


class VehicleDynamics(ABC):
    """A fixed-wing UAV flying the demanded bank and airspeed.

    ``north``/``east`` (m), ``airspeed`` (m/s) and ``heading`` (rad) are its motion
    through the air, :attr:`speed` and :attr:`course` over the ground; ``bank`` is the
    flown bank, ``bank_command`` the accepted demand. ``roll_time_constant`` and
    ``tuning`` are retuned in flight by PARAM_SET
    (:class:`~sim_autopilot.world.airframe.GuidedAirframe`).
    """

    limits: VehicleLimits
    roll_time_constant: float
    tuning: ArduPlaneTuning | None
    north: float
    east: float
    airspeed: float
    heading: float
    bank: float
    bank_command: float

    @classmethod
    @abstractmethod
    def from_setup(cls, setup: VehicleSetup) -> VehicleDynamics:
        """The model for a scenario's vehicle."""

    @property
    @abstractmethod
    def speed(self) -> float:
        """Ground speed (m/s)."""

    @property
    @abstractmethod
    def course(self) -> float:
        """Course over the ground (rad, clockwise from north)."""

    @property
    @abstractmethod
    def state(self) -> UAVState:
        """The ground track (what GNSS measures)."""

    @abstractmethod
    def set_wind(self, north: float, east: float, down: float = 0.0) -> None:
        """The wind at the vehicle (m/s, NED, where it blows to)."""

    @abstractmethod
    def command_bank(self, bank: float) -> float:
        """Set the demanded bank (clamped to the roll limit); returns what was accepted."""

    @abstractmethod
    def command_speed(self, target: float, rate: float) -> None:
        """Move the airspeed to ``target`` (clamped to the limits) at ``rate`` m/s^2."""

    @abstractmethod
    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds."""
