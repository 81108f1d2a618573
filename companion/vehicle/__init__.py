"""The vehicle as the companion sees it: the port interface, split by concern (sensors,
commands, reports, limits), the data it carries (fixes, snapshots) and the small state
holders every implementation shares (state history, radar queue, zone book, autopilot
watch, origin). Nothing here knows MAVLink; :mod:`companion.mavlink.vehicle` implements
the port over MAVLink and :mod:`sim_autopilot.runs.inprocess` over the simulated world."""

from companion.vehicle.fixes import Fix, PositionFix
from companion.vehicle.history import StateHistory, StateSample
from companion.vehicle.port import (
    Authority,
    Commands,
    Limits,
    Reports,
    Sensors,
    Snapshot,
    VehiclePort,
)
from companion.vehicle.radar import RadarCadence, RadarFix, RadarQueue
from companion.vehicle.watch import AutopilotWatch
from companion.vehicle.zones import MAX_LIVE_ZONES, ZoneBook, ZoneReach

__all__ = [
    "MAX_LIVE_ZONES",
    "Authority",
    "AutopilotWatch",
    "Commands",
    "Fix",
    "Limits",
    "PositionFix",
    "RadarCadence",
    "RadarFix",
    "RadarQueue",
    "Reports",
    "Sensors",
    "Snapshot",
    "StateHistory",
    "StateSample",
    "VehiclePort",
    "ZoneBook",
    "ZoneReach",
]
