"""The vehicle as the companion sees it: the port interface and the small state holders
every implementation shares (state history, radar queue, zone book, autopilot watch,
origin). Nothing here knows MAVLink; :mod:`companion.mavlink.vehicle` implements the
port over MAVLink and :mod:`sim_autopilot.runs.inprocess` over the simulated world."""

from companion.vehicle.history import StateHistory, StateSample
from companion.vehicle.port import Authority, Snapshot, VehiclePort
from companion.vehicle.radar import RadarCadence, RadarFix, RadarQueue
from companion.vehicle.watch import AutopilotWatch
from companion.vehicle.zones import MAX_LIVE_ZONES, ZoneBook

__all__ = [
    "MAX_LIVE_ZONES",
    "Authority",
    "AutopilotWatch",
    "RadarCadence",
    "RadarFix",
    "RadarQueue",
    "Snapshot",
    "StateHistory",
    "StateSample",
    "VehiclePort",
    "ZoneBook",
]
