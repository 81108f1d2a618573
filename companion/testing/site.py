"""The test site: origin, the vehicle's identities, a short scenario and a field config."""

from __future__ import annotations

import math
from typing import Any

from companion.config import FieldConfig, load_config
from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.types import VehicleLimits

__all__ = ["ALT", "COMPANION_COMP", "FOREIGN_SYS", "FRAME", "ORIGIN", "PAPER_LIMITS", "SYS",
           "field_config", "short_scenario"]

#: The reference scenario's origin (and every fake's).
ORIGIN: dict[str, float] = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}
FRAME = LocalFrame(ORIGIN["lat_deg"], ORIGIN["lon_deg"], ORIGIN["alt_m"])
#: Altitude (m above the origin) the fakes report.
ALT = 120.0
#: The vehicle's system id, another vehicle's, and the companion's component id.
SYS = 1
FOREIGN_SYS = 99
COMPANION_COMP = mc.MAV_COMP_ID_ONBOARD_COMPUTER
#: The paper's airframe: 12-30 m/s, 3 m/s^2, 35 deg of bank.
PAPER_LIMITS = VehicleLimits(12.0, 30.0, 3.0, math.radians(35.0))


def field_config(**overrides: Any) -> FieldConfig:
    """The companion's config at the test site (dotted ``overrides`` on top)."""
    return load_config(None, {"origin": ORIGIN, **overrides})


def short_scenario(name: str, duration_s: float, obstacle: tuple[float, float] = (0.0, 280.0),
                   **extra: Any) -> dict[str, Any]:
    """A short reference-like scenario whose UAV track crosses a small zone at ``obstacle``
    (north, east), with randomized starts."""
    north, east = obstacle
    return {
        "name": name,
        # the sim autopilot flies the vehicle's envelope, as the bundled scenarios do
        "autopilot_params": {"AIRSPEED_MIN": 12, "AIRSPEED_MAX": 30, "AIRSPEED_CRUISE": 20,
                             "ROLL_LIMIT_DEG": 35, "STALL_PREVENTION": 0},
        **extra,
        "duration_s": duration_s,
        "origin": dict(ORIGIN),
        "uav": {"north": -200, "east": -100, "speed": 20, "heading_deg": 90, "altitude_m": 120,
                "limits": {"speed_min": 12, "speed_max": 30, "accel_max": 3,
                           "bank_max_deg": 35}},
        "target": {"north": 0, "east": 0, "vel_north": 0, "vel_east": 15,
                   "accel_noise_std": 0.05},
        "radar": {"sigma_r": 0.01, "sigma_phi": 0.0001, "period_s": 1.0},
        "obstacle_detection_range_m": 500,
        "obstacles": [{"north": north, "east": east, "r_nofly": 25, "r_danger": 60}],
        "randomize": {"uav_position_std_m": 20, "obstacle_position_std_m": 15},
    }
