"""Vehicle dynamics: the continuous form of kinematic model (1), at the physics rate.

The aircraft flies through the air at airspeed ``v`` and heading ``psi``, and the air
moves with the wind ``w`` (:meth:`VehicleDynamics.set_wind`; calm by default):
``dn/dt = v cos(psi) + w_n``, ``de/dt = v sin(psi) + w_e``, ``dpsi/dt = g tan(phi) / v``
(a coordinated turn). :attr:`KinematicDynamics.state` is the ground track (ground speed
and course), what GNSS measures; in calm air it is model (1) itself. Integrated with the
midpoint rule at the physics step (the planner keeps the discrete model: a realistic
mismatch).

How bank and airspeed follow the autopilot's demands (``uav.response`` in a scenario):

* ``ideal`` (no :class:`ArduPlaneTuning`, the paper's vehicle): the bank follows the
  demand at once or through the first-order lag ``roll_time_constant`` (SIM_ROLL_TC);
  the airspeed ramps linearly to the demand at the demanded rate (at most
  ``accel_max``).
* ``arduplane``: the bank loop of ``AP_RollController::get_servo_out()`` -- the demanded
  roll rate is the bank error over RLL2SRV_TCONST, limited to RLL2SRV_RMAX (0 = no
  limit), and the rate loop is taken as ideal: a first-order bank response with that
  time constant, rate limited. The airspeed as ArduPlane's GUIDED flies it: the demand
  moves at the commanded acceleration (``Plane::calc_airspeed_errors()``, the
  GUIDED_CHANGE_SPEED ramp of ``guided_state.target_airspeed_accel``); TECS rate-limits
  it (``AP_TECS::_update_speed_demand()``: up by at most ``0.5 STEdot_max / V`` with
  ``STEdot_max = TECS_CLMB_MAX g``, down by ``0.5 TECS_SINK_MIN g / V``,
  ``_update_STE_rate_lim()``), and the airspeed follows that demand as a first-order lag
  of time constant TECS_TIME_CONST (the energy loops of ``_update_throttle_with_airspeed()``
  and ``_update_pitch()`` remove the errors over ``timeConstant()``), its rate within
  ``accel_max``.
"""

from __future__ import annotations

import math

from companion.maths.angles import wrap_pi
from companion.maths.exact_step import G
from companion.maths.models import clamp
from companion.types import UAVState, VehicleLimits
from sim_autopilot.vehicle.dynamics import ArduPlaneTuning, VehicleDynamics, VehicleSetup


class KinematicDynamics(VehicleDynamics):
    """A fixed-wing UAV in coordinated, level flight at constant altitude.

    ``airspeed`` and ``heading`` are its motion through the air; ``speed`` and ``course``
    over the ground. ``tuning`` None: the ideal response; else ArduPlane's (module doc).
    """

    def __init__(self, state: UAVState, limits: VehicleLimits, roll_time_constant: float = 0.0,
                 tuning: ArduPlaneTuning | None = None) -> None:
        self.limits = limits
        self.roll_time_constant = roll_time_constant
        self.tuning = tuning
        # Python floats (not numpy scalars): the physics step is scalar arithmetic.
        self.north = float(state.north)
        self.east = float(state.east)
        self.airspeed = float(clamp(state.speed, limits.speed_min, limits.speed_max))
        self.heading = float(state.course)
        self.bank = 0.0
        self.bank_command = 0.0
        self.speed_target = self.airspeed
        self.speed_rate = 0.0
        self.airspeed_demand = self.airspeed  # Plane's target_airspeed_cm (arduplane)
        self.tecs_demand = self.airspeed  # AP_TECS::_TAS_dem_adj (arduplane)
        self.wind = (0.0, 0.0)

    @classmethod
    def from_setup(cls, setup: VehicleSetup) -> KinematicDynamics:
        """Started calm (the world sets the wind before the first step); the ArduPlane
        response for ``uav.response: arduplane``, else the ideal one."""
        return cls(setup.start, setup.limits, setup.roll_time_constant,
                   setup.tuning if setup.response == "arduplane" else None)

    @property
    def calm(self) -> bool:
        return self.wind == (0.0, 0.0)

    @property
    def speed(self) -> float:
        """Ground speed (m/s)."""
        if self.calm:
            return self.airspeed
        return math.hypot(*self.ground_velocity)

    @property
    def course(self) -> float:
        """Course over the ground (rad, clockwise from north)."""
        if self.calm:
            return self.heading
        vn, ve = self.ground_velocity
        return math.atan2(ve, vn)

    @property
    def ground_velocity(self) -> tuple[float, float]:
        """(north, east) m/s: the air velocity plus the wind."""
        return (self.airspeed * math.cos(self.heading) + self.wind[0],
                self.airspeed * math.sin(self.heading) + self.wind[1])

    @property
    def state(self) -> UAVState:
        """The ground track (what GNSS measures)."""
        return UAVState(self.north, self.east, self.speed, self.course)

    def set_wind(self, north: float, east: float, down: float = 0.0) -> None:
        """The wind at the vehicle (m/s, NED, where it blows to); the vertical is ignored
        (the kinematic model holds its altitude)."""
        del down
        self.wind = (float(north), float(east))

    def command_bank(self, bank: float) -> float:
        """Set the demanded bank (clamped to the roll limit); returns what was accepted."""
        lim = self.limits.bank_max
        self.bank_command = clamp(bank if math.isfinite(bank) else 0.0, -lim, lim)
        return self.bank_command

    def command_speed(self, target: float, rate: float) -> None:
        """Move the airspeed to ``target`` (clamped to the limits) at ``rate`` m/s^2
        (0 = hold). Ideal: the airspeed itself ramps, at most at ``accel_max``;
        arduplane: the demand ramps at ``rate`` and the airframe follows it."""
        self.speed_target = clamp(target, self.limits.speed_min, self.limits.speed_max)
        self.speed_rate = abs(rate) if self.tuning is not None else min(
            abs(rate), self.limits.accel_max)

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds (the physics rate's inner loop: locals, no properties)."""
        tuning = self.tuning
        airspeed = self.airspeed
        if tuning is not None:
            self._roll_arduplane(dt, tuning)
            new_speed = self._speed_arduplane(dt, tuning)
        else:
            self._roll_ideal(dt)
            dv = self.speed_target - airspeed
            max_dv = self.speed_rate * dt
            new_speed = airspeed + clamp(dv, -max_dv, max_dv)
        v_mid = 0.5 * (airspeed + new_speed)
        rate = G * math.tan(self.bank) / max(v_mid, 1e-3)
        heading = self.heading
        th_mid = heading + 0.5 * rate * dt
        north = self.north + v_mid * dt * math.cos(th_mid)
        east = self.east + v_mid * dt * math.sin(th_mid)
        wind = self.wind
        if wind != (0.0, 0.0):  # not calm
            north += wind[0] * dt
            east += wind[1] * dt
        self.north, self.east = north, east
        self.heading = wrap_pi(heading + rate * dt)
        self.airspeed = new_speed

    def _roll_ideal(self, dt: float) -> None:
        if self.roll_time_constant > 0.0:
            alpha = 1.0 - math.exp(-dt / self.roll_time_constant)
            self.bank += alpha * (self.bank_command - self.bank)
        else:
            self.bank = self.bank_command

    def _roll_arduplane(self, dt: float, tuning: ArduPlaneTuning) -> None:
        """Bank error / RLL2SRV_TCONST as the roll rate, within RLL2SRV_RMAX: the exact
        first-order step, its size capped by the rate limit."""
        step = (1.0 - math.exp(-dt / tuning.roll_tc)) * (self.bank_command - self.bank)
        cap = tuning.roll_rate_max * dt
        self.bank += clamp(step, -cap, cap)

    def _speed_arduplane(self, dt: float, tuning: ArduPlaneTuning) -> float:
        """The airspeed after ``dt``: demand ramp, TECS rate limit, first-order lag."""
        ramp = self.speed_rate * dt
        self.airspeed_demand += clamp(self.speed_target - self.airspeed_demand, -ramp, ramp)
        v = max(self.airspeed, 3.0)  # AP_TECS: the airspeed estimate is at least 3 m/s
        up = 0.5 * tuning.climb_max * G / v * dt
        down = 0.5 * tuning.sink_min * G / v * dt
        self.tecs_demand += clamp(self.airspeed_demand - self.tecs_demand, -down, up)
        lim = self.limits
        self.tecs_demand = clamp(self.tecs_demand, lim.speed_min, lim.speed_max)
        dv = (1.0 - math.exp(-dt / tuning.tecs_tc)) * (self.tecs_demand - self.airspeed)
        cap = lim.accel_max * dt
        return self.airspeed + clamp(dv, -cap, cap)
