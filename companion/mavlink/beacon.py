"""The target's GPS beacon over MAVLink: GLOBAL_POSITION_INT or FOLLOW_TARGET from its system.

**Routing** (:func:`companion.mavlink.router.route`). The vehicle
listens to one system, its autopilot's, and rejects every other (``foreign_system``).
With ``target.source: beacon`` exactly two messages of exactly one other system are
taken here instead: GLOBAL_POSITION_INT and FOLLOW_TARGET from ``beacon_system_id``
(and ``beacon_component`` when set), as ArduPilot's Follow mode takes its target
(``AP_Follow::handle_msg()``, ``handle_global_position_int_message()``,
``handle_follow_target_message()`` in ``libraries/AP_Follow/AP_Follow.cpp``: only from
``FOLL_SYSID``; a position of exactly lat = lon = 0 is no fix; FOLLOW_TARGET only with
``est_capabilities`` bit 0, position). The beacon's messages reach the companion as
the autopilot relays them (ArduPilot forwards a broadcast message from one link to
the others, ``MAVLink_routing::check_and_forward()``), on the autopilot's address.

The beacon cannot claim the autopilot's identity: its id is never the vehicle's (the
routing only asks here for a system that is not the vehicle's, and the config refuses
a beacon id equal to a pinned ``mavlink.system_id``), its positions never enter the
UAV state history, and the identity rule (:mod:`companion.mavlink.identity`) elects a
system by its autopilot heartbeats, which a beacon that only sends positions never
sends. A beacon that is itself an ArduPilot vehicle (heartbeats and positions) is a
second autopilot to that rule: pin ``mavlink.system_id`` then.

Stamps are put on the autopilot clock by :class:`~companion.vehicle.beacon.BeaconClock`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from companion.frames import LocalFrame
from companion.mavlink.message import Message
from companion.stats import ServiceStats
from companion.vehicle.beacon import (
    BeaconClock,
    BeaconQueue,
    BeaconReport,
    TargetSection,
    fix_covariance,
)
from companion.vehicle.fixes import PositionFix

__all__ = ["BEACON_MESSAGES", "BeaconFixes", "BeaconInput", "beacon_report"]

#: The beacon's messages the companion reads.
BEACON_MESSAGES = frozenset({"GLOBAL_POSITION_INT", "FOLLOW_TARGET"})
_FOLLOW_TARGET_POS = 1  # est_capabilities bit 0


def beacon_report(name: str, fields: Mapping[str, Any], frame: LocalFrame
                  ) -> tuple[int, float, float, tuple[float, float] | None]:
    """(stamp ms on the beacon's clock, north, east, declared (var_n, var_e) or None) of
    one beacon message; ``ValueError(reason)`` for one that is no position fix."""
    if name == "FOLLOW_TARGET":
        if not int(fields["est_capabilities"]) & _FOLLOW_TARGET_POS:
            raise ValueError("beacon_no_position")
        stamp = int(fields["timestamp"])
        cov = fields.get("position_cov") or (0.0, 0.0)
        declared: tuple[float, float] | None = (float(cov[0]), float(cov[1]))
    else:
        stamp, declared = int(fields["time_boot_ms"]), None
    lat_e7, lon_e7 = int(fields["lat"]), int(fields["lon"])
    if lat_e7 == 0 and lon_e7 == 0:
        raise ValueError("beacon_no_fix")  # AP_Follow ignores exactly (0, 0) too
    lat, lon = lat_e7 * 1e-7, lon_e7 * 1e-7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError("beacon_position_out_of_range")
    if stamp < 0:
        raise ValueError("beacon_bad_stamp")
    n, e, _ = frame.to_ned(lat, lon, frame.alt_m)
    if not (math.isfinite(n) and math.isfinite(e)):
        raise ValueError("beacon_position_out_of_range")
    return stamp, n, e, declared


class BeaconFixes:
    """Beacon reports to stamped position fixes: the part the MAVLink vehicle and the
    in-process sim vehicle share (the sim passes its reports through the same fields)."""

    def __init__(self, settings: TargetSection) -> None:
        self.settings = settings
        self.clock = BeaconClock()
        self.queue = BeaconQueue()

    def report(self, name: str, fields: Mapping[str, Any], frame: LocalFrame,
               arrival_s: float) -> None:
        """Queue one report that arrived at ``arrival_s`` (receiver's clock)."""
        stamp, n, e, declared = beacon_report(name, fields, frame)
        cov = fix_covariance(self.settings.beacon_std_m,
                             declared if self.settings.beacon_declared_cov else None)
        self.queue.add(BeaconReport(self.clock.receiver_time(stamp, arrival_s), arrival_s,
                                    np.array([n, e]), cov))

    def on_autopilot(self, t_ms: int, arrival_s: float) -> None:
        """An autopilot position stamped ``t_ms`` arrived at ``arrival_s``."""
        self.clock.on_autopilot(t_ms, arrival_s)

    def take(self, t_us: int) -> list[PositionFix]:
        return self.queue.take(t_us, self.clock)

    def restart(self) -> None:
        """The autopilot clock restarted (or another vehicle): its offset and the fixes
        stamped on it go."""
        self.clock.restart_autopilot()
        self.queue.clear()


class BeaconInput(BeaconFixes):
    """The beacon's side of the vehicle port's routing (see the module docstring)."""

    def __init__(self, settings: TargetSection, stats: ServiceStats,
                 clock: Callable[[], float], frame: Callable[[], LocalFrame | None]) -> None:
        super().__init__(settings)
        self._stats = stats
        self._now = clock
        self._frame = frame

    def accepts(self, msg: Message, vehicle_id: int | None) -> bool:
        """Whether ``msg`` is a report of the configured beacon (never the vehicle's)."""
        s = self.settings
        return (s.beacon and msg.name in BEACON_MESSAGES
                and msg.src_system == s.beacon_system_id and msg.src_system != vehicle_id
                and s.beacon_component in (None, msg.src_component))

    def handler(self, msg: Message, vehicle_id: int | None) -> Callable[[Message], None]:
        """How the port handles a message of a system other than the vehicle's."""
        return self.on_report if self.accepts(msg, vehicle_id) else self._foreign

    def on_report(self, msg: Message) -> None:
        frame = self._frame()
        if frame is None:
            self._stats.reject("waiting_for_origin")
        else:
            self.report(msg.name, msg.fields, frame, self._now())

    def _foreign(self, msg: Message) -> None:
        self._stats.reject("foreign_system")

    def not_beacon(self, msg: Message) -> None:
        """FOLLOW_TARGET from the vehicle's own system (an echo of ours, another
        component's): not the target's report."""
        self._stats.reject("follow_target_not_from_beacon")
