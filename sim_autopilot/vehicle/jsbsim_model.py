"""A 6-DoF aircraft on JSBSim, flown by ArduPlane-like inner loops (``uav.dynamics: jsbsim``).

The same interface as :class:`~sim_autopilot.vehicle.kinematic.KinematicDynamics` (bank and speed
demands in, the vehicle's state out), so the GUIDED mode machine, the fallback and the
limits are the ones the kinematic sim flies. The aircraft is one that ships with the
``jsbsim`` package (``uav.airframe``, e.g. ``J3Cub``); JSBSim steps at its own rate
(:data:`FDM_RATE_HZ`) inside each physics step.

The inner loops are written after ArduPlane's, simplified:

* roll: ``AP_RollController::get_servo_out()`` -- the bank error over the time constant
  ``RLL2SRV_TCONST`` gives a desired roll rate (limited by ``RLL_RATE_MAX``), which a
  feed-forward plus PI rate loop turns into aileron; the rudder coordinates the turn
  from the sideslip (``AP_YawController``'s sideslip damper);
* height and airspeed: TECS (``AP_TECS::_update_throttle_with_airspeed()`` and
  ``_update_pitch()``), reduced to its two ideas: the throttle holds the total energy
  (height plus speed), the pitch trades between them, each a PI loop with ArduPlane's
  time constant ``TECS_TIME_CONST``; the airspeed demand moves at the commanded rate
  (``GUIDED_CHANGE_SPEED``), within the limits.

Wind and turbulence go through JSBSim's atmosphere (``atmosphere/wind-*``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from pathlib import Path

from companion.errors import ConfigError
from companion.frames import LocalFrame
from companion.maths.angles import wrap_pi
from companion.maths.exact_step import G
from companion.maths.models import clamp
from companion.types import UAVState, VehicleLimits
from sim_autopilot.vehicle.dynamics import ArduPlaneTuning, VehicleDynamics, VehicleSetup

log = logging.getLogger(__name__)

#: JSBSim's integration rate (Hz); the model steps this often inside each physics step.
FDM_RATE_HZ = 120.0
_FT = 0.3048
_KT = 0.514444
#: The controls the trim sets, carried over when the aircraft restarts in the wind.
_TRIMMED = ("fcs/throttle-cmd-norm", "fcs/elevator-cmd-norm", "fcs/pitch-trim-cmd-norm",
            "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm")


@dataclass(frozen=True, slots=True)
class InnerLoopGains:
    """The inner loops' gains (tuned for a light aircraft of 20-40 m/s, the J3Cub).

    ``roll_tc`` and ``tecs_tc`` are ArduPlane's ``RLL2SRV_TCONST`` (0.5 s) and
    ``TECS_TIME_CONST`` (5 s) defaults."""

    roll_tc: float = 0.5
    roll_rate_max: float = math.radians(45.0)
    roll_ff: float = 1.0
    roll_p: float = 0.6
    roll_i: float = 1.0
    yaw_beta: float = 2.0
    pitch_p: float = 2.0
    pitch_q: float = 0.6
    path_p: float = 3.0
    pitch_i: float = 1.0
    elevator_i: float = 2.0
    pitch_max: float = math.radians(15.0)
    climb_max: float = 3.0
    tecs_tc: float = 5.0
    throttle_p: float = 3.0
    throttle_i: float = 1.0


def airframe_problem(airframe: str) -> str | None:
    """Why ``airframe`` can't be flown (the package missing, no such aircraft), or None."""
    try:
        import jsbsim
    except ImportError:
        return "uav.dynamics jsbsim needs the jsbsim package: pip install '.[jsbsim]'"
    root = Path(jsbsim.get_default_root_dir()) / "aircraft"
    if not (root / airframe / f"{airframe}.xml").is_file():
        shipped = sorted(p.name for p in root.iterdir() if (p / f"{p.name}.xml").is_file())
        return f"no JSBSim aircraft named {airframe!r} (shipped: {', '.join(shipped)})"
    return None


class JSBSimDynamics(VehicleDynamics):
    """A JSBSim aircraft holding the demanded bank, airspeed and altitude."""

    def __init__(self, state: UAVState, limits: VehicleLimits, *, frame: LocalFrame,
                 altitude_m: float, airframe: str = "J3Cub",
                 wind: tuple[float, float] = (0.0, 0.0),
                 tuning: ArduPlaneTuning | None = None,
                 gains: InnerLoopGains | None = None) -> None:
        try:
            import jsbsim
        except ImportError as exc:  # the optional extra
            raise ConfigError("uav.dynamics: jsbsim needs the jsbsim package "
                              "(pip install '.[jsbsim]')") from exc
        self.limits = limits
        self.gains = gains or InnerLoopGains()
        self.frame = frame
        #: SIM_ROLL_TC's lag belongs to the kinematic model; here the roll loop is the lag.
        self.roll_time_constant = 0.0
        self._tuning: ArduPlaneTuning | None = None
        self.tuning = tuning
        jsbsim.FGJSBBase().debug_lvl = 0  # no start-up banner on stdout
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        if not fdm.load_model(airframe):
            raise ConfigError(f"uav.airframe: no JSBSim aircraft named {airframe!r}")
        fdm.set_dt(1.0 / FDM_RATE_HZ)
        lat, lon, _ = frame.to_geodetic(state.north, state.east, -altitude_m)
        fdm["ic/lat-geod-deg"] = lat
        fdm["ic/long-gc-deg"] = lon
        fdm["ic/h-sl-ft"] = (frame.alt_m + altitude_m) / _FT
        fdm["ic/psi-true-deg"] = math.degrees(state.course) % 360.0
        fdm["ic/vc-kts"] = state.speed / _KT  # an airspeed: the aircraft starts in the wind
        fdm.run_ic()
        fdm["propulsion/set-running"] = -1
        fdm["fcs/mixture-cmd-norm"] = 1.0
        fdm["fcs/throttle-cmd-norm"] = 0.5
        try:  # trim in calm air, then start again in the wind with the trimmed attitude
            fdm["simulation/do_simple_trim"] = 1
        except Exception:  # JSBSim raises its own TrimFailure; fly untrimmed
            log.warning("JSBSim could not trim %s at %.1f m/s; starting untrimmed",
                        airframe, state.speed)
        if wind != (0.0, 0.0):
            alpha, theta = float(fdm["aero/alpha-deg"]), float(fdm["attitude/theta-deg"])
            controls = {k: float(fdm[k]) for k in _TRIMMED}
            fdm["ic/vw-north-fps"], fdm["ic/vw-east-fps"] = wind[0] / _FT, wind[1] / _FT
            fdm["ic/alpha-deg"], fdm["ic/theta-deg"] = alpha, theta
            fdm["ic/vc-kts"] = state.speed / _KT
            fdm.run_ic()
            for k, value in controls.items():
                fdm[k] = value
        self.fdm = fdm
        self.wind = (0.0, 0.0)
        self.set_wind(*wind)
        self.altitude_demand = altitude_m
        self.bank_command = 0.0
        self.speed_target = clamp(state.speed, limits.speed_min, limits.speed_max)
        self.speed_rate = 0.0
        self.airspeed_demand = self.speed_target
        self._throttle_trim = float(fdm["fcs/throttle-cmd-norm"])
        self._pitch_trim = float(fdm["attitude/theta-rad"])
        self._roll_int = 0.0
        self._pitch_int = 0.0
        self._throttle_int = 0.0
        self._elevator_int = 0.0
        self._last_v = state.speed
        self._vdot_f = 0.0
        # Heights are kept relative to the start, so JSBSim's datum does not matter.
        self._ground_ft = float(fdm["position/h-sl-ft"]) - altitude_m / _FT
        self._sync()

    @classmethod
    def from_setup(cls, setup: VehicleSetup) -> JSBSimDynamics:
        """The scenario's ``uav.airframe`` at its altitude, started in the wind, with
        ArduPlane's tuning whatever ``uav.response`` says."""
        return cls(setup.start, setup.limits, frame=setup.frame, altitude_m=setup.altitude_m,
                   airframe=setup.airframe, wind=setup.wind, tuning=setup.tuning)

    # -- the interface the GUIDED mode machine drives ---------------------------------
    @property
    def speed(self) -> float:
        """Ground speed (m/s)."""
        return self._speed

    @property
    def course(self) -> float:
        """Course over the ground (rad, clockwise from north)."""
        return self._course

    @property
    def tuning(self) -> ArduPlaneTuning | None:
        """ArduPlane's RLL2SRV_TCONST, RLL2SRV_RMAX and TECS_TIME_CONST, as the inner loops
        use them (None: :class:`InnerLoopGains`' own); a PARAM_SET retunes them in flight."""
        return self._tuning

    @tuning.setter
    def tuning(self, tuning: ArduPlaneTuning | None) -> None:
        self._tuning = tuning
        if tuning is not None:
            self.gains = replace(self.gains, roll_tc=tuning.roll_tc,
                                 roll_rate_max=min(tuning.roll_rate_max, math.radians(90.0)),
                                 tecs_tc=tuning.tecs_tc)

    @property
    def calm(self) -> bool:
        return self.wind == (0.0, 0.0)

    @property
    def state(self) -> UAVState:
        return UAVState(self.north, self.east, self.speed, self.course)

    def command_bank(self, bank: float) -> float:
        """Set the demanded bank (clamped to the roll limit); returns what was accepted."""
        lim = self.limits.bank_max
        self.bank_command = clamp(bank if math.isfinite(bank) else 0.0, -lim, lim)
        return self.bank_command

    def command_speed(self, target: float, rate: float) -> None:
        """Move the airspeed demand to ``target`` at ``rate`` m/s^2 (0 = hold the demand)."""
        self.speed_target = clamp(target, self.limits.speed_min, self.limits.speed_max)
        self.speed_rate = min(abs(rate), self.limits.accel_max)

    def set_wind(self, north: float, east: float, down: float = 0.0) -> None:
        """The wind (m/s, NED, where it blows to) in JSBSim's atmosphere."""
        self.wind = (float(north), float(east))
        self.fdm["atmosphere/wind-north-fps"] = north / _FT
        self.fdm["atmosphere/wind-east-fps"] = east / _FT
        self.fdm["atmosphere/wind-down-fps"] = down / _FT

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds: the inner loops and JSBSim at :data:`FDM_RATE_HZ`."""
        n = max(1, round(dt * FDM_RATE_HZ))
        h = dt / n
        for _ in range(n):
            self._ramp_demand(h)
            self._inner_loops(h)
            self.fdm.run()
        self._sync()

    # -- internals ---------------------------------------------------------------------
    def _ramp_demand(self, h: float) -> None:
        step = self.speed_rate * h
        self.airspeed_demand += clamp(self.speed_target - self.airspeed_demand, -step, step)

    def _inner_loops(self, h: float) -> None:
        g, fdm = self.gains, self.fdm
        # Roll (AP_RollController): angle error -> rate demand -> aileron.
        phi = float(fdm["attitude/phi-rad"])
        rate_dem = clamp((self.bank_command - phi) / g.roll_tc, -g.roll_rate_max,
                         g.roll_rate_max)
        rate_err = rate_dem - float(fdm["velocities/p-rad_sec"])
        self._roll_int = clamp(self._roll_int + rate_err * h, -0.3, 0.3)
        fdm["fcs/aileron-cmd-norm"] = clamp(
            g.roll_ff * rate_dem + g.roll_p * rate_err + g.roll_i * self._roll_int, -1.0, 1.0)
        # Sideslip damper (AP_YawController): rudder against the sideslip.
        fdm["fcs/rudder-cmd-norm"] = clamp(-g.yaw_beta * float(fdm["aero/beta-rad"]), -1.0, 1.0)
        # TECS, reduced: rate demands from the height and speed errors over the time
        # constant; the throttle closes the total energy rate, the pitch the flight path.
        v = float(fdm["velocities/vt-fps"]) * _FT
        vs = max(v, 1.0)
        height = self._height()
        climb = float(fdm["velocities/h-dot-fps"]) * _FT
        vdot = self._vdot(v, h)
        hdot_dem = clamp((self.altitude_demand - height) / g.tecs_tc, -g.climb_max, g.climb_max)
        vdot_dem = clamp((self.airspeed_demand - v) / g.tecs_tc, -self.limits.accel_max,
                         self.limits.accel_max)
        energy_rate_err = (vdot_dem - vdot) / G + (hdot_dem - climb) / vs  # per g
        self._throttle_int = clamp(self._throttle_int + g.throttle_i * energy_rate_err * h,
                                   -0.5, 0.5)
        fdm["fcs/throttle-cmd-norm"] = clamp(
            self._throttle_trim + g.throttle_p * energy_rate_err + self._throttle_int, 0.0, 1.0)
        path_err = (hdot_dem - climb) / vs
        self._pitch_int = clamp(self._pitch_int + g.pitch_i * path_err * h, -0.2, 0.2)
        pitch_dem = clamp(self._pitch_trim + hdot_dem / vs + g.path_p * path_err
                          + self._pitch_int, -g.pitch_max, g.pitch_max)
        theta = float(fdm["attitude/theta-rad"])
        # The pitch rate a level turn needs (AP_PitchController::_get_coordination_rate_offset):
        # the damper holds it instead of fighting it.
        turn_q = G * math.tan(clamp(phi, -1.2, 1.2)) * math.sin(phi) / vs
        pitch_err = pitch_dem - theta
        self._elevator_int = clamp(self._elevator_int + g.elevator_i * pitch_err * h, -0.6, 0.6)
        fdm["fcs/elevator-cmd-norm"] = clamp(
            -g.pitch_p * pitch_err - self._elevator_int
            + g.pitch_q * (float(fdm["velocities/q-rad_sec"]) - turn_q), -1.0, 1.0)

    def _vdot(self, v: float, h: float) -> float:
        """The airspeed's rate (m/s^2), differenced and low-passed over 0.2 s."""
        raw = (v - self._last_v) / h
        self._last_v = v
        self._vdot_f += (raw - self._vdot_f) * min(1.0, h / 0.2)
        return self._vdot_f

    def _height(self) -> float:
        """Height above home (m)."""
        return (float(self.fdm["position/h-sl-ft"]) - self._ground_ft) * _FT

    def _sync(self) -> None:
        fdm = self.fdm
        n, e, _ = self.frame.to_ned(float(fdm["position/lat-geod-deg"]),
                                    float(fdm["position/long-gc-deg"]))
        self.north, self.east = n, e
        vn = float(fdm["velocities/v-north-fps"]) * _FT
        ve = float(fdm["velocities/v-east-fps"]) * _FT
        self._speed = math.hypot(vn, ve)
        self._course = wrap_pi(math.atan2(ve, vn)) if self._speed > 0.1 else \
            wrap_pi(float(fdm["attitude/psi-rad"]))
        self.bank = float(fdm["attitude/phi-rad"])
        self.heading = wrap_pi(float(fdm["attitude/psi-rad"]))
        self.ground_velocity = (vn, ve)
        self.airspeed = float(fdm["velocities/vt-fps"]) * _FT
        self.altitude = self._height()
