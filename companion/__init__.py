"""Fisher-information target tracking with collision-cone avoidance, as a MAVLink
companion service.

The pinned public API: the data types, the guidance core and its configuration,
the policies, and the exception root. Everything else is internal.

Importing the package caps BLAS at one thread unless the environment says otherwise:
the optimisers make thousands of tiny BLAS calls per second, and a multi-threaded
BLAS spinning up its pool for each made decisions 5-50x slower on a loaded 2-core
companion computer (measured with benchmarks/decision_time.py).
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from companion.errors import ConfigError, GuidanceError, LinkError  # noqa: E402
from companion.guidance import (  # noqa: E402 - after the BLAS cap
    POLICIES,
    GuidanceConfig,
    GuidanceCore,
    make_policy,
)
from companion.types import (  # noqa: E402 - after the BLAS cap
    Control,
    Decision,
    RadarMeasurement,
    TargetEstimate,
    UAVState,
    VehicleLimits,
    Zone,
)

__version__ = "0.1.0"


def limit_blas_threads() -> None:
    """Cap BLAS thread pools at one thread in a process where numpy is already loaded."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)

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
    "limit_blas_threads",
    "make_policy",
]
