"""A recording vehicle port for unit tests (the decision step's and loop's).

:class:`RecordingPort` stands where the MAVLink vehicle port stands in the service: the
decision loop reads the authority, the zones and the radar from it and sends every
command and report to it, and the port keeps them in order in ``calls``, so a test
asserts what the vehicle would have been told, and when.
"""

from __future__ import annotations

import math
from typing import Any

from companion.types import RadarMeasurement, TargetEstimate, UAVState, VehicleLimits, Zone
from companion.vehicle import Authority, RadarFix, Snapshot, StateSample, VehiclePort
from companion.vehicle.port import Severity

__all__ = ["RecordingPort", "radar_fix"]


def radar_fix(t_ms: int, uav: UAVState, target: tuple[float, float]) -> RadarFix:
    """A noiseless radar fix at ``t_ms`` of ``target`` (north, east) seen from ``uav``."""
    dn, de = target[0] - uav.north, target[1] - uav.east
    meas = RadarMeasurement(t_ms * 1e-3, math.hypot(dn, de), math.atan2(de, dn))
    return RadarFix(t_ms * 1000, meas, uav)


class RecordingPort(VehiclePort):
    """Records every command and report as ``(kind, value)`` in ``calls``, in order.

    Kinds and values: ``airspeed`` ``(airspeed, ramp)``, ``bank`` ``(bank, stamp_ms)``,
    ``release`` None, ``reposition`` ``(north, east, altitude_m)``, ``estimate`` and
    ``decision`` the stamp, ``status`` the text, ``policy`` the name. ``auth`` is the
    authority it reports, ``zones`` and ``wind`` (north, east; m/s) those of every
    snapshot, ``fixes`` the radar fixes still to be taken (one is taken once its stamp
    is due).
    """

    def __init__(self, auth: Authority | None = None) -> None:
        self.calls: list[tuple[str, Any]] = []
        self.auth = auth if auth is not None else Authority(True)
        self.zones: tuple[Zone, ...] = ()
        self.wind = (0.0, 0.0)
        self.fixes: list[RadarFix] = []
        self.severities: list[Severity] = []  # of each status, in order

    async def next_decision_state(self) -> StateSample:  # pragma: no cover - unused
        raise NotImplementedError("the tests drive DecisionLoop.cycle themselves")

    @property
    def epoch(self) -> int:
        return 0

    def authority(self) -> Authority:
        return self.auth

    def snapshot(self, sample: StateSample) -> Snapshot:
        return Snapshot(sample, self.zones, self.wind, self.auth)

    def take_radar(self, t_us: int) -> list[RadarFix]:
        due = [f for f in self.fixes if f.t_us <= t_us]
        self.fixes = [f for f in self.fixes if f.t_us > t_us]
        return due

    def set_airspeed(self, airspeed: float, ramp: float) -> None:
        self.calls.append(("airspeed", (airspeed, ramp)))

    def set_bank(self, bank: float, stamp_ms: int) -> None:
        self.calls.append(("bank", (bank, stamp_ms)))

    def release(self) -> None:
        self.calls.append(("release", None))

    def reposition(self, north: float, east: float, altitude_m: float) -> None:
        self.calls.append(("reposition", (north, east, altitude_m)))

    def report_estimate(self, estimate: TargetEstimate, stamp_ms: int) -> None:
        self.calls.append(("estimate", stamp_ms))

    def report_decision(self, decision_time_s: float, info_gain: float, stamp_ms: int) -> None:
        self.calls.append(("decision", stamp_ms))

    def report_status(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.calls.append(("status", text))
        self.severities.append(severity)

    def report_policy(self, name: str) -> None:
        self.calls.append(("policy", name))

    def within_limits(self, limits: VehicleLimits) -> VehicleLimits:
        return limits

    def take_limits_changed(self) -> bool:
        return False

    def names(self) -> list[str]:
        """The kinds of the calls, in order."""
        return [c[0] for c in self.calls]

    def of(self, kind: str) -> list[Any]:
        """The values of the calls of one kind, in order."""
        return [c[1] for c in self.calls if c[0] == kind]

    def statuses(self) -> list[str]:
        return self.of("status")

    def banks(self) -> list[float]:
        """The bank angles commanded, in order."""
        return [bank for bank, _ in self.of("bank")]
