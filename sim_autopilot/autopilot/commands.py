"""The simulated ArduPlane's commands (COMMAND_LONG / COMMAND_INT) and speed demands.

A mixin of :class:`sim_autopilot.autopilot.modes.GuidedModeMachine`. ArduPilot turns every
COMMAND_LONG into a COMMAND_INT first (``GCS_MAVLINK::try_command_long_as_command_int()``:
param5/6 scaled by 1e7 for the commands that store a location, frame GLOBAL), so
:meth:`GuidedCommands.command` takes COMMAND_INT's params ``[p1, p2, p3, p4, x, y, z]``
and its frame. Each handler follows the named ArduPlane function:

* ``MAV_CMD_GUIDED_CHANGE_SPEED`` / ``_ALTITUDE`` / ``_HEADING``:
  ``GCS_MAVLINK_Plane::handle_command_int_guided_slew_commands()``; UNSUPPORTED on a
  firmware built without ``AP_PLANE_OFFBOARD_GUIDED_SLEW_ENABLED`` (SIM_GUIDED_SLEW 0).
  The airspeed ramps at param3 (0 = 1000 m/s/s, ``ModeGuided::handle_change_airspeed()``).
  The altitude target is tracked and reported (:attr:`demanded_altitude`), not flown:
  model (1) keeps its altitude. The heading target is flown with
  ``ModeGuided::update()``'s bank limit ``atan(accel / g)``.
* ``MAV_CMD_DO_REPOSITION``: ``handle_command_int_do_reposition()``.
* ``MAV_CMD_DO_CHANGE_ALTITUDE``: ``handle_command_int_DO_CHANGE_ALTITUDE()``.
* ``MAV_CMD_DO_CHANGE_SPEED``: ``handle_command_DO_CHANGE_SPEED()`` ->
  ``Plane::do_change_speed()``.
* ``MAV_CMD_DO_SET_MODE``: ``GCS_MAVLINK::handle_command_do_set_mode()``;
  ``MAV_CMD_NAV_LOITER_UNLIM`` / ``_RETURN_TO_LAUNCH`` / ``MISSION_START`` switch mode
  as ``GCS_MAVLINK_Plane::handle_command_int_packet()`` does.
* ``MAV_CMD_COMPONENT_ARM_DISARM``: a disarm in flight needs the force magic 21196.
* ``MAV_CMD_DO_FENCE_ENABLE``: ``GCS_MAVLINK::handle_command_do_fence_enable()``.

The airspeed demand is ``Plane::calc_airspeed_errors()``'s choice: GUIDED_CHANGE_SPEED's
target in GUIDED, else DO_CHANGE_SPEED's (GUIDED, AUTO), else AIRSPEED_CRUISE; raised by
the ground-speed undershoot while MIN_GROUNDSPEED is set, and kept within
AIRSPEED_MIN..MAX. Every speed here is an airspeed, as ArduPlane's: the wind acts through
the MIN_GROUNDSPEED raise only (:meth:`GuidedCommands.min_groundspeed_offset`).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Sequence

from companion.frames import LocalFrame
from companion.maths.angles import wrap_pi
from companion.maths.exact_step import G
from companion.maths.models import clamp
from companion.mavlink import constants as mc
from companion.mavlink.messages import f32, from_deg_e7
from sim_autopilot.autopilot.fence import SimFence
from sim_autopilot.autopilot.navigation import NavState, Waypoint
from sim_autopilot.autopilot.params import ParamTable

#: ArduPlane's acceleration for GUIDED_CHANGE_SPEED with param3 = 0 ("at once").
INSTANT_ACCEL = 1000.0
#: param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm (ArduPilot's magic).
FORCE_DISARM_MAGIC = 21196.0
# common.xml values not in companion.mavlink.constants.
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_CHANGE_ALTITUDE = 186
MAV_CMD_DO_FENCE_ENABLE = 207
MAV_CMD_MISSION_START = 300
MAV_CMD_GUIDED_CHANGE_ALTITUDE = 43001
MAV_CMD_GUIDED_CHANGE_HEADING = 43002
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11
PLANE_MODE_AVOID_ADSB = 14
HEADING_TYPE_COURSE_OVER_GROUND = 0
HEADING_TYPE_HEADING = 1
HEADING_TYPE_DEFAULT = 2
#: Commands whose COMMAND_LONG param5/6 are a latitude/longitude (scaled by 1e7 into x/y).
LOCATION_COMMANDS = frozenset({mc.MAV_CMD_DO_SET_HOME, mc.MAV_CMD_DO_REPOSITION,
                               195, 201})  # + DO_SET_ROI_LOCATION, DO_SET_ROI
_SLEW_COMMANDS = frozenset({mc.MAV_CMD_GUIDED_CHANGE_SPEED, MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                            MAV_CMD_GUIDED_CHANGE_HEADING})
#: ``g2.guidedHeading`` P gain: 5000 centidegrees of bank per radian of heading error.
_HEADING_P = 50.0


class GuidedCommands:
    """Command handling of the mode machine (see the module docstring)."""

    # Provided by GuidedModeMachine:
    params: ParamTable
    frame: LocalFrame
    fence: SimFence
    mode: int
    armed: bool
    state: NavState | None
    waypoint: Waypoint | None
    guided_radius: float
    #: Whether DO_REPOSITION's radius is flown (``ModeGuided::set_radius_and_direction()``,
    #: ArduPlane 4.2 on); ArduPlane 4.1 has no ``active_radius_m`` and circles the point
    #: at WP_LOITER_RAD whatever radius is sent.
    reposition_radius: bool
    loiter_direction: int
    rejected: Counter[str]
    messages: deque[tuple[int, str]]

    def _init_demands(self, initial_airspeed: float | None) -> None:
        self._guided_speed: tuple[float, float] | None = None
        self._undershoot_offset = 0.0  # last_groundspeed_undershoot_offset
        # The sim starts mid-flight: as if a DO_CHANGE_SPEED had set its start speed.
        self._new_airspeed: float | None = initial_airspeed
        self.guided_altitude: tuple[float, float] | None = None  # (m above home, m/s)
        self.guided_heading: tuple[int, float, float] | None = None  # (type, rad, m/s/s)

    def _reset_demands(self) -> None:
        """``Mode::enter()``: back to the cruise airspeed, no offboard targets."""
        self._guided_speed = None
        self._new_airspeed = None
        self.guided_altitude = None
        self.guided_heading = None

    def airspeed_demand(self) -> tuple[float, float]:
        """(airspeed, ramp m/s/s) demanded of the airframe now."""
        p = self.params.value
        accel = p("SIM_ACCEL_MAX")
        if self.mode == mc.PLANE_MODE_GUIDED and self._guided_speed is not None:
            target, accel = self._guided_speed
        elif self.mode in (mc.PLANE_MODE_GUIDED, mc.PLANE_MODE_AUTO) and (
                self._new_airspeed is not None):
            target = self._new_airspeed
        else:
            target = p("AIRSPEED_CRUISE")
        target += self.min_groundspeed_offset(target)
        lo, hi = sorted((p("AIRSPEED_MIN"), p("AIRSPEED_MAX")))
        return clamp(target, lo, hi), accel

    def min_groundspeed_offset(self, target: float) -> float:
        """The airspeed added to ``target`` to hold MIN_GROUNDSPEED (m/s).

        ``Plane::calc_gndspeed_undershoot()``: the undershoot is MIN_GROUNDSPEED less the
        ground velocity's component along the heading (a tail wind counts, a wind from
        behind the wing's line does not run away with it). ``calc_airspeed_errors()``:
        the offset is airspeed + undershoot - target when positive, rounded to whole
        m/s, and a fall of less than 1.2 m/s keeps the previous offset (hysteresis
        against a TECS oscillation). Calm air: ``max(target, MIN_GROUNDSPEED)`` to the
        metre per second."""
        min_gs = self.params.value("MIN_GROUNDSPEED")
        state = self.state
        if min_gs <= 0.0 or state is None:
            self._undershoot_offset = 0.0
            return 0.0
        forward = state.speed * math.cos(state.course - state.yaw)
        offset = max(state.air + (min_gs - forward) - target, 0.0)
        offset = float(int(offset + 0.5))
        last = self._undershoot_offset
        if offset < last and last - offset < 1.2:
            offset = last
        self._undershoot_offset = offset
        return offset

    def heading_bank(self, state: NavState) -> float | None:
        """``ModeGuided::update()``'s GUIDED_CHANGE_HEADING bank, if a heading is set: the
        error to the yaw (HEADING_TYPE_HEADING) or to the ground course (COURSE_OVER_GROUND)."""
        if self.guided_heading is None:
            return None
        kind, heading, accel = self.guided_heading
        limit = math.atan(accel / G)
        own = state.yaw if kind == HEADING_TYPE_HEADING else state.course
        return clamp(math.radians(_HEADING_P * wrap_pi(heading - own)), -limit, limit)

    # -- dispatch ---------------------------------------------------------------------

    def command(self, command: int, params: Sequence[float], now: float,
                frame: int = mc.MAV_FRAME_GLOBAL) -> int:
        """Handle a command (COMMAND_INT params 1..4, x, y, z); return its MAV_RESULT."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if command in _SLEW_COMMANDS:
            result = self._guided_slew(command, p, frame)
        elif command == mc.MAV_CMD_DO_REPOSITION:
            result = self._reposition(p, frame, now)
        elif command == MAV_CMD_DO_CHANGE_ALTITUDE:
            result = self._do_change_altitude(p[0], int(p[1]))
        elif command == mc.MAV_CMD_DO_CHANGE_SPEED:
            result = self._do_change_speed(p[0], p[1], p[2])
        elif command == mc.MAV_CMD_DO_SET_MODE:
            result = self._do_set_mode(int(p[0]), int(p[1]), now)
        elif command == mc.MAV_CMD_NAV_LOITER_UNLIM:
            result = self._do_set_mode(1, mc.PLANE_MODE_LOITER, now)
        elif command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self._do_set_mode(1, mc.PLANE_MODE_RTL, now)
        elif command == MAV_CMD_MISSION_START:
            result = (mc.MAV_RESULT_DENIED if p[0] or p[1]
                      else self._do_set_mode(1, mc.PLANE_MODE_AUTO, now))
        elif command == mc.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm_disarm(p[0], p[1])
        elif command == MAV_CMD_DO_FENCE_ENABLE:
            result = self._fence_enable(p[0])
        else:
            result = mc.MAV_RESULT_UNSUPPORTED
        if result != mc.MAV_RESULT_ACCEPTED:
            self.rejected[f"cmd_{command}_result_{result}"] += 1
        return result

    # Provided by GuidedModeMachine.
    def _do_set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        raise NotImplementedError

    def _enter_mode(self, mode: int, now: float, reason: str) -> None:
        raise NotImplementedError

    def set_guided_wp(self, wp: Waypoint) -> None:
        raise NotImplementedError

    # -- guided slew commands -----------------------------------------------------------

    def _guided_slew(self, command: int, p: list[float], frame: int) -> int:
        """``GCS_MAVLINK_Plane::handle_command_int_guided_slew_commands()``: UNSUPPORTED
        without AP_PLANE_OFFBOARD_GUIDED_SLEW_ENABLED; every case FAILS outside GUIDED
        ("command is only valid in guided mode") before it reads its params."""
        if not self.params.value("SIM_GUIDED_SLEW"):
            return mc.MAV_RESULT_UNSUPPORTED
        if self.mode != mc.PLANE_MODE_GUIDED:
            return mc.MAV_RESULT_FAILED
        if command == mc.MAV_CMD_GUIDED_CHANGE_SPEED:
            return self._change_speed(p[0], p[1], p[2])
        if command == MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            return self._change_altitude(p[6], p[2], frame)
        return self._change_heading(p[0], p[1], p[2])

    def _change_speed(self, speed_type: float, airspeed: float, accel: float) -> int:
        if int(speed_type) != mc.SPEED_TYPE_AIRSPEED:
            return mc.MAV_RESULT_DENIED
        if not (math.isfinite(airspeed) and math.isfinite(accel)):
            return mc.MAV_RESULT_DENIED
        lo, hi = f32(self.params.value("AIRSPEED_MIN")), f32(self.params.value("AIRSPEED_MAX"))
        if not lo <= airspeed <= hi:
            return mc.MAV_RESULT_FAILED
        self._guided_speed = (airspeed, INSTANT_ACCEL if accel == 0.0 else abs(accel))
        return mc.MAV_RESULT_ACCEPTED

    def _change_altitude(self, z: float, rate: float, frame: int) -> int:
        if z in (-1.0, 0.0) or not math.isfinite(z):  # "disallow -1 and dangerous zero"
            return mc.MAV_RESULT_DENIED
        altitude = self.altitude_above_home(frame, z)
        if altitude is None:
            return mc.MAV_RESULT_DENIED
        self.guided_altitude = (altitude, INSTANT_ACCEL if rate == 0.0 else abs(rate))
        return mc.MAV_RESULT_ACCEPTED

    def _change_heading(self, heading_type: float, heading_deg: float, accel: float) -> int:
        if not 0.0 <= heading_deg < 360.0:
            return mc.MAV_RESULT_DENIED
        kind = int(heading_type)
        if kind == HEADING_TYPE_DEFAULT:
            self.guided_heading = None
            return mc.MAV_RESULT_ACCEPTED
        if kind not in (HEADING_TYPE_COURSE_OVER_GROUND, HEADING_TYPE_HEADING):
            return mc.MAV_RESULT_DENIED
        self.guided_heading = (kind, wrap_pi(math.radians(heading_deg)), max(accel, 0.05))
        return mc.MAV_RESULT_ACCEPTED

    # -- position commands ------------------------------------------------------------

    def altitude_above_home(self, frame: int, z: float) -> float | None:
        """An altitude in a MAVLink frame as metres above home (None: frame unsupported,
        as ``mavlink_coordinate_frame_to_location_alt_frame()``). The terrain is flat at
        home's altitude, so terrain-relative is home-relative."""
        if frame in (mc.MAV_FRAME_GLOBAL, mc.MAV_FRAME_GLOBAL_INT):
            return z - self.frame.alt_m
        if frame in (mc.MAV_FRAME_GLOBAL_RELATIVE_ALT, mc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                     MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            return z
        return None

    def _reposition(self, p: list[float], frame: int, now: float) -> int:
        """``handle_command_int_do_reposition()``."""
        x, y, z = int(p[4]), int(p[5]), p[6]
        altitude = self.altitude_above_home(frame, z)
        if altitude is None or not (abs(x) <= 900_000_000 and abs(y) <= 1_800_000_000):
            return mc.MAV_RESULT_DENIED  # location_from_command_t() failed
        relative = frame not in (mc.MAV_FRAME_GLOBAL, mc.MAV_FRAME_GLOBAL_INT)
        if (x == 0 and y == 0) or (relative and z == 0.0) or not math.isfinite(z):
            return mc.MAV_RESULT_DENIED  # Location::sanitize() had to change it
        ccw = not (math.isnan(p[3]) or p[3] == 0.0)
        north, east, _ = self.frame.to_ned(from_deg_e7(x), from_deg_e7(y))
        if not self.fence.location_within(north, east, altitude):
            self.messages.append((mc.MAV_SEVERITY_WARNING, "Destination outside fence"))
            return mc.MAV_RESULT_FAILED  # LogErrorCode::DEST_OUTSIDE_FENCE
        if not (int(p[1]) & MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
                or self.mode == mc.PLANE_MODE_GUIDED):
            return mc.MAV_RESULT_FAILED
        self._enter_mode(mc.PLANE_MODE_GUIDED, now, "GCS_COMMAND")
        self.guided_heading = None
        self.set_guided_wp(Waypoint(north, east, altitude, ccw))
        if self.reposition_radius and not math.isnan(p[2]) and p[2] > 0.0:
            # ModeGuided::set_radius_and_direction() (absent in 4.1)
            self.guided_radius = min(abs(p[2]), 65535.0)
            self.loiter_direction = -1 if ccw else 1
        return mc.MAV_RESULT_ACCEPTED

    def _do_change_altitude(self, altitude: float, frame: int) -> int:
        """``handle_command_int_DO_CHANGE_ALTITUDE()`` -> ``handle_change_alt_request()``."""
        above_home = self.altitude_above_home(frame, altitude)
        if above_home is None or not math.isfinite(altitude):
            return mc.MAV_RESULT_DENIED
        wp = self.waypoint
        if wp is not None:
            self.waypoint = Waypoint(wp.north, wp.east, above_home, wp.ccw)
        return mc.MAV_RESULT_ACCEPTED

    # -- DO_CHANGE_SPEED, arming ------------------------------------------------------

    def _do_change_speed(self, speed_type: float, speed: float, throttle: float) -> int:
        """``handle_command_DO_CHANGE_SPEED()`` and ``Plane::do_change_speed()``."""
        if self.mode not in (mc.PLANE_MODE_GUIDED, PLANE_MODE_AVOID_ADSB, mc.PLANE_MODE_AUTO):
            return mc.MAV_RESULT_FAILED  # failsafe and pilot modes ignore it
        kind = int(speed_type) if math.isfinite(speed_type) else -1
        p = self.params.value
        if kind == mc.SPEED_TYPE_AIRSPEED and math.isfinite(speed):
            if speed == -2.0:
                self._new_airspeed = None  # back to AIRSPEED_CRUISE
                return mc.MAV_RESULT_ACCEPTED
            if p("AIRSPEED_MIN") <= speed <= p("AIRSPEED_MAX"):
                self._new_airspeed = speed
                self.messages.append((mc.MAV_SEVERITY_INFO, f"Set airspeed {int(speed)} m/s"))
                return mc.MAV_RESULT_ACCEPTED
        elif kind == mc.SPEED_TYPE_GROUNDSPEED and math.isfinite(speed):
            self.messages.append((mc.MAV_SEVERITY_INFO, f"Set groundspeed {int(speed)}"))
            self.params.set("MIN_GROUNDSPEED", speed)
            return mc.MAV_RESULT_ACCEPTED
        if 0.0 < throttle <= 100.0:
            return mc.MAV_RESULT_ACCEPTED  # a throttle change: nothing to model
        return mc.MAV_RESULT_FAILED

    def _fence_enable(self, action: float) -> int:
        """``GCS_MAVLINK::handle_command_do_fence_enable()``: 0 disable, 1 enable, 2 the
        floor off. (ArduPilot does not save this to FENCE_ENABLE; the sim sets it.)"""
        if action in (0.0, 1.0):
            self.params.set("FENCE_ENABLE", action)
            return mc.MAV_RESULT_ACCEPTED
        if action == 2.0:
            self.fence.disable_floor()
            return mc.MAV_RESULT_ACCEPTED
        return mc.MAV_RESULT_FAILED

    def _arm_disarm(self, arm: float, force: float) -> int:
        if arm == 1.0:
            self.armed = True
            return mc.MAV_RESULT_ACCEPTED
        if arm == 0.0:
            if force != FORCE_DISARM_MAGIC:
                return mc.MAV_RESULT_FAILED  # flying: ArduPlane refuses an unforced disarm
            self.armed = False
            return mc.MAV_RESULT_ACCEPTED
        return mc.MAV_RESULT_DENIED
