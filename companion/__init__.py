"""Fisher-information target tracking with collision-cone avoidance, as a MAVLink
companion service.

The pinned public API: the data types, the guidance core and its configuration,
the policies, and the exception root. Everything else is internal.
"""

from companion.errors import ConfigError, GuidanceError, LinkError
from companion.guidance import (
    POLICIES,
    GuidanceConfig,
    GuidanceCore,
    make_policy,
)
from companion.types import (
    Control,
    Decision,
    RadarMeasurement,
    TargetEstimate,
    UAVState,
    VehicleLimits,
    Zone,
)

__version__ = "0.1.0"

__all__ = [
    "POLICIES",
    "ConfigError",
    "Control",
    "Decision",
    "GuidanceConfig",
    "GuidanceCore",
    "GuidanceError",
    "LinkError",
    "RadarMeasurement",
    "TargetEstimate",
    "UAVState",
    "VehicleLimits",
    "Zone",
    "__version__",
    "make_policy",
]
