"""The vehicle models (physics): the :class:`~sim_autopilot.vehicle.dynamics.VehicleDynamics`
interface, and :data:`DYNAMICS`, the models by their ``uav.dynamics`` name. A new model
is one module here and one entry below."""

from __future__ import annotations

from sim_autopilot.vehicle.dynamics import VehicleDynamics
from sim_autopilot.vehicle.jsbsim_model import JSBSimDynamics
from sim_autopilot.vehicle.kinematic import KinematicDynamics

#: The vehicle models by ``uav.dynamics`` name.
DYNAMICS: dict[str, type[VehicleDynamics]] = {
    "kinematic": KinematicDynamics,
    "jsbsim": JSBSimDynamics,
}
