"""The vehicle port: the vehicle as the companion sees it, split by concern.

In the manner of MAVSDK's plugins, one interface per concern: :class:`Sensors` (UAV
states on the autopilot clock, radar measurements paired with the state at their
time, zones, wind, whether the autopilot hands over control, link loss),
:class:`Commands` (bank and airspeed setpoints, the fallback loiter point),
:class:`Reports` (target estimate, decision values, status text) and :class:`Limits`
(the vehicle's own limits, within which the guidance's must stay). :class:`VehiclePort`
is all four, plus the port's own I/O (:meth:`VehiclePort.run`). Nothing here knows a
wire protocol: :class:`companion.mavlink.vehicle.MavlinkVehicle` implements it over
MAVLink, :class:`sim_autopilot.runs.inprocess.SimVehicle` over the simulated world with the
wire's rounding. A new transport (MAVSDK, say) is one new implementation of this class.
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum

from companion.types import TargetEstimate, VehicleLimits, Zone
from companion.vehicle.fixes import Fix
from companion.vehicle.history import StateSample

__all__ = ["Authority", "Commands", "Limits", "Reports", "Sensors", "Severity", "Snapshot",
           "VehiclePort"]


class Severity(IntEnum):
    """Status severities, the syslog levels (RFC 5424) MAVLink's MAV_SEVERITY also uses."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True, slots=True)
class Authority:
    """Whether the companion may command now, and if not, why."""

    may_command: bool
    reason: str = ""


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What the port knows at a decision instant: the UAV state decided on, the zones in
    view, the wind estimate (velocity it blows towards, n/e m/s) and the authority."""

    sample: StateSample
    zones: tuple[Zone, ...]
    wind: tuple[float, float]
    authority: Authority

    @property
    def time(self) -> float:
        return self.sample.t_ms * 1e-3


class Sensors(ABC):
    """What the vehicle tells: states, measurements, zones, wind, authority, link loss."""

    @abstractmethod
    async def next_decision_state(self) -> StateSample:
        """The UAV state of the next decision instant k*T of the autopilot clock (waits)."""

    @property
    @abstractmethod
    def epoch(self) -> int:
        """Autopilot clock restarts seen: a new epoch invalidates the track and the clock."""

    @abstractmethod
    def authority(self) -> Authority:
        """Whether the companion may command now."""

    @abstractmethod
    def snapshot(self, sample: StateSample) -> Snapshot:
        """The port's view at ``sample``'s time."""

    @abstractmethod
    def take_radar(self, t_us: int) -> Sequence[Fix]:
        """Remove and return the measurements (radar, and beacon fixes) stamped up to
        ``t_us``, oldest first."""

    async def await_radar(self, t_ms: int, period_ms: int) -> None:  # noqa: B027 - optional
        """Wait briefly for a measurement due at ``t_ms`` that has not arrived yet."""

    async def wait_link_lost(self) -> None:
        """Return once the link to the autopilot has been lost (each loss once). A port
        whose link cannot be lost never returns."""
        await asyncio.Event().wait()


class Commands(ABC):
    """What the companion demands. Never raises: a failed send is the port's to count
    and log, never the decision loop's to handle."""

    @abstractmethod
    def set_airspeed(self, airspeed: float, ramp: float) -> None:
        """Demand an airspeed (m/s), reached at ``ramp`` m/s^2."""

    @abstractmethod
    def set_bank(self, bank: float, stamp_ms: int) -> None:
        """Demand a bank angle (rad), decided on the state at ``stamp_ms``; the port keeps
        it alive (re-sends) until it is replaced, released or too old."""

    @abstractmethod
    def release(self) -> None:
        """Stop holding a bank: the autopilot's own navigation takes over."""

    def reposition(self, north: float, east: float, altitude_m: float) -> None:  # noqa: B027
        """Move the autopilot's guided waypoint (where it circles once no bank is forced)
        to ``north``, ``east`` (m from the origin) at ``altitude_m`` (as the port's
        :class:`StateSample` altitudes). A port without one keeps the autopilot's own."""


class Reports(ABC):
    """What the companion tells the ground. Never raises, as :class:`Commands`."""

    @abstractmethod
    def report_estimate(self, estimate: TargetEstimate, stamp_ms: int) -> None:
        """Tell the ground (and any follower) the target estimate."""

    @abstractmethod
    def report_decision(self, decision_time_s: float, info_gain: float, stamp_ms: int) -> None:
        """Tell the ground how long the decision took and the information it expects."""

    def report_no_command(self, stamp_ms: int) -> None:  # noqa: B027
        """The decision of ``stamp_ms`` is made and commands no bank (sent last, after any
        reposition). A port whose peer needs no such word does nothing."""

    @abstractmethod
    def report_status(self, text: str, severity: Severity = Severity.INFO) -> None:
        """A status line for the operator (mode changes, faults)."""

    @abstractmethod
    def report_policy(self, name: str) -> None:
        """Announce the policy in use (again whenever the link reappears)."""


class Limits(ABC):
    """The vehicle's own limits (an autopilot's airspeed range and bank cap)."""

    @abstractmethod
    def within_limits(self, limits: VehicleLimits) -> VehicleLimits:
        """``limits`` within the vehicle's own (``limits`` itself while those are unknown)."""

    @abstractmethod
    def take_limits_changed(self) -> bool:
        """Whether the vehicle's limits changed since the last call (then the guidance is
        configured again with :meth:`within_limits`)."""

    def take_notes(self) -> list[str]:
        """What the vehicle said of its limits and boundaries since the last call, for
        the next decision's record: which limits were applied and from where, that they
        stayed unknown, that the fence could not be read (none by default)."""
        return []


class VehiclePort(Sensors, Commands, Reports, Limits):
    """The vehicle, by concern (see the module docstring), and the port's own I/O."""

    async def run(self) -> None:
        """The port's own tasks (reading the link, heartbeats, re-sending), until
        cancelled; a failure propagates. A port without I/O of its own waits."""
        await asyncio.Event().wait()

    def link_rejected(self) -> Mapping[str, int]:
        """What the link under the port refused so far, by reason (none without one)."""
        return {}

    async def close(self) -> None:
        """Release what the port holds (its link)."""
