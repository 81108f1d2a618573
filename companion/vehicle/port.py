"""The vehicle port: the vehicle as the companion sees it, split by concern.

In the manner of MAVSDK's plugins: **state and sensors** (UAV states on the autopilot
clock, radar measurements paired with the state at their time, zones, wind, whether
the autopilot hands over control), **commands** (bank and airspeed setpoints, the
fallback loiter point) and **reports** (target estimate, decision values, status
text). Nothing here knows a wire protocol:
:class:`companion.mavlink.vehicle.MavlinkVehicle` implements it over MAVLink,
:class:`sim_autopilot.runs.inprocess.SimVehicle` over the simulated world with the wire's
rounding. A new transport (MAVSDK, say) is one new implementation of this class.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

from companion.types import TargetEstimate, Zone
from companion.vehicle.beacon import Fix
from companion.vehicle.history import StateSample

__all__ = ["Authority", "Severity", "Snapshot", "VehiclePort"]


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


class VehiclePort(ABC):
    """The vehicle by concern. Commands and reports never raise: a failed send is the
    port's to count and log, never the decision loop's to handle."""

    # -- state and sensors ------------------------------------------------------------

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

    # -- commands ---------------------------------------------------------------------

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

    # -- reports ----------------------------------------------------------------------

    @abstractmethod
    def report_estimate(self, estimate: TargetEstimate, stamp_ms: int) -> None:
        """Tell the ground (and any follower) the target estimate."""

    @abstractmethod
    def report_decision(self, decision_time_s: float, info_gain: float, stamp_ms: int) -> None:
        """Tell the ground how long the decision took and the information it expects."""

    @abstractmethod
    def report_status(self, text: str, severity: Severity = Severity.INFO) -> None:
        """A status line for the operator (mode changes, faults)."""

    @abstractmethod
    def report_policy(self, name: str) -> None:
        """Announce the policy in use (again whenever the link reappears)."""
