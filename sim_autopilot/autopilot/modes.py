"""An ArduPlane-like flight-mode and GUIDED state machine (pure: no I/O, no clock).

Reproduces what ArduPlane does with a companion computer's commands and when they
stop, as read from ArduPilot's source (file and function named at each behaviour):

* **Guided waypoint.** Entering GUIDED (and at start: the sim starts in GUIDED) sets
  the guided waypoint to the position and altitude of that moment, as
  ``ModeGuided::_enter()`` -> ``Plane::set_guided_WP(current_loc)``; DO_REPOSITION moves
  it (:mod:`sim_autopilot.autopilot.commands`), and so does the fence's GUIDED action.
* **Forced roll.** ``SET_ATTITUDE_TARGET`` is honoured only in GUIDED
  (``GCS_MAVLINK_Plane::handle_set_attitude_target``): type mask inverted, roll forced
  when the roll-rate or the attitude bit is set, so ``0xC6`` means "roll from q; pitch
  and throttle to the autopilot". ``ModeGuided::update()`` holds it (clamped to
  ROLL_LIMIT_DEG) for 3 s after the last setpoint, then ``calc_nav_roll()`` takes over:
  ``ModeGuided::navigate()`` -> ``Plane::update_loiter()`` flies to the guided waypoint
  and circles it at WP_LOITER_RAD, holding its altitude (the DO_REPOSITION radius only
  with ``reposition_radius``: ArduPlane 4.2's ``ModeGuided::active_radius_m``; 4.1,
  the scenarios' default, ignores it).
  Not a loiter about wherever the roll lapsed: after kilometres of tracking, the
  aircraft flies back to where GUIDED was entered.
* **Stall prevention.** With STALL_PREVENTION set, every bank demand (forced or the
  autopilot's own) is capped by ``Plane::update_load_factor()``
  (:func:`sim_autopilot.autopilot.navigation.load_factor_roll_limit`).
* **QuadPlane.** With Q_ENABLE and Q_GUIDED_MODE, reaching the guided waypoint starts a
  VTOL loiter (``Plane::update_loiter_update_nav()`` sets ``vtol_loiter``), and
  ``ModeGuided::update()`` then returns into ``quadplane.guided_update()`` before the
  forced-roll code: roll setpoints no longer act. Model (1) cannot hover, so the sim
  circles the point instead; ``_enter()``'s projection by the stopping distance is not
  modelled.
* **Fence.** :meth:`GuidedModeMachine.fence_check` is ``Plane::fence_check()``, run at
  10 Hz while the fence is enabled (:mod:`sim_autopilot.autopilot.fence`).
* **Other modes.** LOITER circles where it was entered (``ModeLoiter::_enter()`` ->
  ``do_loiter_at_location()``), RTL circles home at RTL_ALTITUDE with RTL_RADIUS
  (``do_RTL()``), AUTO with no mission switches to RTL (``Plane::exit_mission_callback()``),
  CIRCLE banks at a third of the roll limit (``ModeCircle::update()``); MANUAL, FBWA,
  STABILIZE, FBWB and CRUISE hold the wings level (there is no pilot).
* **Mode changes** (``GCS_MAVLINK::_set_mode_common()``, ``Plane::set_mode()``,
  ``Mode::enter()``): without the custom-mode flag DENIED; an unknown mode FAILED;
  the current mode a no-op; entering a mode clears the forced roll, the speed and
  altitude demands (back to AIRSPEED_CRUISE) and starts the fence's manual recovery.

Commands are in :mod:`sim_autopilot.autopilot.commands`. The machine is driven by the caller's
clock (``now`` in seconds); :meth:`update` takes the vehicle's state and returns the
bank and airspeed demands for the vehicle dynamics, which add the roll lag. The
parameters (:mod:`sim_autopilot.autopilot.params`) are read live, so PARAM_SET takes effect at once.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import Any

from companion.frames import LocalFrame
from companion.maths.models import clamp
from companion.mavlink import constants as mc
from companion.mavlink.messages import quaternion_bank
from sim_autopilot.autopilot.commands import GuidedCommands
from sim_autopilot.autopilot.fence import SimFence, fence_names
from sim_autopilot.autopilot.navigation import (
    NAV_PERIOD_S,
    LoiterPoint,
    NavState,
    Waypoint,
    load_factor_roll_limit,
    loiter_bank,
)
from sim_autopilot.autopilot.params import (
    FENCE_ACTION_AUTOLAND_OR_RTL,
    FENCE_ACTION_GUIDED,
    FENCE_ACTION_GUIDED_THR_PASS,
    FENCE_ACTION_RTL,
    ParamTable,
    autopilot_params,
)

#: Modes in which the autopilot flies to a point and circles it.
NAVIGATING_MODES = frozenset({mc.PLANE_MODE_LOITER, mc.PLANE_MODE_RTL, mc.PLANE_MODE_GUIDED})
#: Modes in which the sim holds the wings level.
LEVEL_MODES = frozenset(
    {mc.PLANE_MODE_MANUAL, mc.PLANE_MODE_STABILIZE, mc.PLANE_MODE_FBWA,
     mc.PLANE_MODE_FBWB, mc.PLANE_MODE_CRUISE}
)
KNOWN_MODES = NAVIGATING_MODES | LEVEL_MODES | {mc.PLANE_MODE_AUTO, mc.PLANE_MODE_CIRCLE}
#: ``ModeReason`` values the machine tells apart (libraries/AP_Vehicle/ModeReason.h).
REASON_INITIALISED = "INITIALISED"
REASON_GCS_COMMAND = "GCS_COMMAND"
REASON_FENCE_BREACHED = "FENCE_BREACHED"
REASON_FENCE_RETURN_PREVIOUS_MODE = "FENCE_RETURN_PREVIOUS_MODE"
REASON_MISSION_END = "MISSION_END"
#: ``AC_FENCE_MANUAL_RECOVERY_TIME_MIN``: fence actions pause this long after a mode change.
FENCE_MANUAL_RECOVERY_S = 10.0
#: ``LOITER_RADIUS_DEFAULT`` (ArduPlane/config.h), used when WP_LOITER_RAD is within +-1 m.
LOITER_RADIUS_DEFAULT = 60.0
_FENCE_ACTIONS_WITH_MODE = frozenset(
    {FENCE_ACTION_RTL, FENCE_ACTION_GUIDED, FENCE_ACTION_GUIDED_THR_PASS,
     FENCE_ACTION_AUTOLAND_OR_RTL}
)
_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class Setpoint:
    """What the autopilot demands of the airframe now: bank (rad) and airspeed ramp.

    ``loitering``: the autopilot is flying its own navigation (no forced roll)."""

    bank: float
    airspeed: float
    accel: float
    loitering: bool = False


@dataclass(frozen=True, slots=True)
class ModeLimits:
    """The limits the machine enforces now, read from the parameters."""

    roll_limit: float  # rad, ROLL_LIMIT_DEG
    airspeed_min: float  # m/s, AIRSPEED_MIN
    airspeed_max: float  # m/s, AIRSPEED_MAX
    airspeed_cruise: float  # m/s, AIRSPEED_CRUISE
    loiter_radius: float  # m, WP_LOITER_RAD (signed: negative = counter-clockwise)
    stall_prevention: bool  # STALL_PREVENTION


def forces_roll(type_mask: int) -> bool:
    """Whether ArduPlane takes the roll from ``q`` for this SET_ATTITUDE_TARGET mask."""
    attitude_mask = (type_mask ^ 0xFF) & 0b1000_0111
    return bool(attitude_mask & 0b1000_0001) or attitude_mask == 0b1000_0000


class GuidedModeMachine(GuidedCommands):
    """Mode, arming and the GUIDED setpoints of one simulated ArduPlane.

    Starts airborne, armed, in GUIDED. ``params`` is the live parameter table (ArduPlane
    defaults if None); ``frame`` the local frame whose origin is home (needed to decode
    DO_REPOSITION's latitude and longitude); ``initial_airspeed`` the airspeed demand
    before any command (None = AIRSPEED_CRUISE). ``rejected`` counts refused inputs by
    reason; ``guided_timeouts`` the forced rolls dropped after 3 s; ``max_abs_bank`` the
    largest bank demand handed to the airframe; ``messages`` the STATUSTEXTs to send.
    """

    def __init__(
        self,
        params: ParamTable | None = None,
        *,
        frame: LocalFrame | None = None,
        initial_airspeed: float | None = None,
        reposition_radius: bool = True,
    ) -> None:
        self.params = params if params is not None else autopilot_params()
        self.frame = frame if frame is not None else LocalFrame(0.0, 0.0, 0.0)
        self.fence = SimFence(self.params)
        self.mode = mc.PLANE_MODE_GUIDED
        self.mode_reason = REASON_INITIALISED
        self.previous_mode = mc.PLANE_MODE_GUIDED
        self.armed = True
        self.failsafe: str | None = None  # a failsafe's name while one is active
        self.rejected: Counter[str] = Counter()
        self.messages: deque[tuple[int, str]] = deque(maxlen=64)
        self.guided_timeouts = 0
        self.max_abs_bank = 0.0
        self.mode_changes = 0
        self.state: NavState | None = None
        self.waypoint: Waypoint | None = None  # set from the state at the first update
        self.guided_radius = 0.0  # ModeGuided::active_radius_m (0 = WP_LOITER_RAD)
        self.reposition_radius = reposition_radius
        self.loiter_direction = 1  # loiter.direction: +1 clockwise, -1 counter-clockwise
        self.loiter_reached = False  # loiter.start_time_ms != 0
        self.vtol_loiter = False
        self.throttle_passthru = False
        self._forced_roll: float | None = None
        self._forced_roll_time = -math.inf
        self._nav_bank = 0.0
        self._next_tick: float | None = None
        self._recovery_until = -math.inf
        self._init_demands(initial_airspeed)

    # -- parameters -----------------------------------------------------------------

    def p(self, name: str) -> float:
        return self.params.value(name)

    @property
    def limits(self) -> ModeLimits:
        return ModeLimits(
            roll_limit=math.radians(clamp(self.p("ROLL_LIMIT_DEG"), 0.0, 90.0)),
            airspeed_min=self.p("AIRSPEED_MIN"),
            airspeed_max=self.p("AIRSPEED_MAX"),
            airspeed_cruise=self.p("AIRSPEED_CRUISE"),
            loiter_radius=self.p("WP_LOITER_RAD"),
            stall_prevention=bool(self.p("STALL_PREVENTION")),
        )

    @property
    def quadplane_guided(self) -> bool:
        """``quadplane.guided_mode_enabled()``: Q_ENABLE and Q_GUIDED_MODE set."""
        return bool(self.p("Q_ENABLE")) and bool(self.params.value("Q_GUIDED_MODE"))

    # -- inputs ---------------------------------------------------------------------

    def observe(self, state: NavState) -> None:
        """Record the vehicle state (what ``current_loc`` is for mode entries)."""
        self.state = state
        if self.waypoint is None:  # the sim starts in GUIDED: ModeGuided::_enter()
            self.waypoint = Waypoint(state.north, state.east, state.altitude)

    def set_attitude_target(self, fields: Any, now: float) -> bool:
        """Apply a SET_ATTITUDE_TARGET; False (and counted) when ArduPlane would ignore it."""
        if self.mode != mc.PLANE_MODE_GUIDED:
            self.rejected["attitude_not_guided"] += 1
            return False
        if not forces_roll(int(fields.get("type_mask", 0xFF))):
            self.rejected["attitude_mask_no_roll"] += 1
            return False
        q = [float(v) for v in fields.get("q", ())]
        if len(q) != 4 or not all(math.isfinite(v) for v in q) or sum(v * v for v in q) < 1e-6:
            self.rejected["attitude_bad_quaternion"] += 1
            return False
        if self.vtol_loiter:
            # Stored by handle_set_attitude_target, but ModeGuided::update() returns into
            # quadplane.guided_update() before reading it.
            self.rejected["attitude_vtol_loiter"] += 1
        self._forced_roll = quaternion_bank(q)
        self._forced_roll_time = now
        return True

    def set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        """SET_MODE message semantics (ArduPilot acks it with command = 11)."""
        return self._do_set_mode(base_mode, custom_mode, now)

    # -- outputs --------------------------------------------------------------------

    def update(self, now: float, state: NavState) -> Setpoint:
        """The demands at time ``now`` for a vehicle in ``state``."""
        self.observe(state)
        if self._next_tick is None or now >= self._next_tick - _EPS:
            self._tick(now, state)
        navigating = False
        bank = 0.0
        if self.mode == mc.PLANE_MODE_GUIDED:
            if self._forced_roll is not None and now - self._forced_roll_time >= (
                mc.GUIDED_FORCED_ROLL_TIMEOUT_S
            ):
                self._forced_roll = None
                self.guided_timeouts += 1
                self._tick(now, state)  # calc_nav_roll() from now on: navigate at once
            if self._forced_roll is not None and not self.vtol_loiter:
                bank = self._forced_roll
            else:
                bank, navigating = self._nav_bank, self.guided_heading is None
        elif self.mode in NAVIGATING_MODES:
            bank, navigating = self._nav_bank, True
        elif self.mode == mc.PLANE_MODE_CIRCLE:
            bank = self.limits.roll_limit / 3.0
        lim = self.limits
        bank = clamp(bank, -lim.roll_limit, lim.roll_limit)
        if lim.stall_prevention:
            cap = load_factor_roll_limit(state.air, lim.airspeed_min, lim.roll_limit)
            bank = clamp(bank, -cap, cap)
        self.max_abs_bank = max(self.max_abs_bank, abs(bank))
        airspeed, accel = self.airspeed_demand()
        return Setpoint(bank, airspeed, accel, loitering=navigating)

    def next_event(self) -> float:
        """Sim time at which :meth:`update`'s answer changes by itself: the forced roll's
        expiry, and the 10 Hz navigation and fence ticks while they are running."""
        events = [math.inf]
        if self.mode == mc.PLANE_MODE_GUIDED and self._forced_roll is not None:
            events.append(self._forced_roll_time + mc.GUIDED_FORCED_ROLL_TIMEOUT_S)
        if self._next_tick is not None and self._ticking():
            events.append(self._next_tick)
        return min(events)

    @property
    def mode_name(self) -> str:
        return mc.PLANE_MODE_NAMES.get(self.mode, f"MODE{self.mode}")

    @property
    def forced_roll_active(self) -> bool:
        return self.mode == mc.PLANE_MODE_GUIDED and self._forced_roll is not None

    def loiter_point(self) -> LoiterPoint | None:
        """Where the autopilot's own navigation goes: ``next_WP_loc`` with the radius and
        direction ``update_loiter()`` uses."""
        wp = self.waypoint
        if wp is None:
            return None
        radius = self.guided_radius if self.mode == mc.PLANE_MODE_GUIDED else 0.0
        direction = self.loiter_direction
        if self.mode == mc.PLANE_MODE_RTL and abs(self.p("RTL_RADIUS")) > 1.0:
            radius = self.p("RTL_RADIUS")
            direction = -1 if radius < 0 else 1
        if abs(radius) > 1.0:
            return LoiterPoint(wp.north, wp.east, wp.altitude, abs(radius), direction)
        loiter_rad = self.p("WP_LOITER_RAD")
        radius = LOITER_RADIUS_DEFAULT if abs(loiter_rad) <= 1.0 else abs(loiter_rad)
        direction = -1 if (wp.ccw or loiter_rad < 0) else 1
        return LoiterPoint(wp.north, wp.east, wp.altitude, radius, direction)

    @property
    def demanded_altitude(self) -> float | None:
        """The altitude (m above home) the autopilot is asked to fly at: the guided
        waypoint's, or GUIDED_CHANGE_ALTITUDE's target (the airframe itself holds its
        altitude: model (1) is planar)."""
        if self.mode == mc.PLANE_MODE_GUIDED and self.guided_altitude is not None:
            return self.guided_altitude[0]
        if self.waypoint is not None:
            return self.waypoint.altitude
        return None if self.state is None else self.state.altitude

    def system_status(self) -> int:
        """HEARTBEAT system_status as ``GCS_MAVLINK_Plane::vehicle_system_status()``:
        CRITICAL while ``any_failsafe_triggered()`` (RC, GCS, battery, ADS-B failsafes;
        a fence breach is not one of them), ACTIVE while flying, STANDBY disarmed."""
        if self.failsafe is not None:
            return mc.MAV_STATE_CRITICAL
        return mc.MAV_STATE_ACTIVE if self.armed else mc.MAV_STATE_STANDBY

    # -- the 10 Hz loop: navigate() and fence_check() ---------------------------------

    def _ticking(self) -> bool:
        own_nav = self.mode in NAVIGATING_MODES and not self.forced_roll_active
        return own_nav or bool(self.fence.enabled()) or (
            self.mode == mc.PLANE_MODE_GUIDED and self.quadplane_guided)

    def _tick(self, now: float, state: NavState) -> None:
        """What ArduPlane's 10 Hz tasks do: ``fence_check()`` and ``navigate()``."""
        self._tick_body(now, state)
        self._next_tick = now + NAV_PERIOD_S  # after: a mode change inside asked for "soon"

    def _tick_body(self, now: float, state: NavState) -> None:
        if self.fence.enabled() or self.fence.breaches or (
                self.mode_reason == REASON_FENCE_BREACHED):
            self.fence_check(now, state)
        point = self.loiter_point()
        if self.mode not in NAVIGATING_MODES or point is None:
            return
        if not self.loiter_reached and point.distance(state) <= point.radius:
            self.loiter_reached = True  # update_loiter(): reached_loiter_target()
        if self.loiter_reached and self.mode == mc.PLANE_MODE_GUIDED and self.quadplane_guided:
            self.vtol_loiter = True
        heading = self.heading_bank(state) if self.mode == mc.PLANE_MODE_GUIDED else None
        self._nav_bank = loiter_bank(state, point) if heading is None else heading

    def fence_check(self, now: float, state: NavState) -> None:
        """``Plane::fence_check()``: check the fence and act on a new breach."""
        fence = self.fence
        orig = fence.breaches
        new = fence.check(state.north, state.east, state.altitude, now)
        if now < self._recovery_until:
            new = 0  # AC_Fence::check(): a pilot's manual recovery (10 s after a mode change)
        if not fence.enabled():
            if (fence.action in _FENCE_ACTIONS_WITH_MODE
                    and self.mode_reason == REASON_FENCE_BREACHED
                    and self.mode == mc.PLANE_MODE_GUIDED):
                self._enter_mode(self.previous_mode, now, REASON_FENCE_RETURN_PREVIOUS_MODE)
            return
        if not self.armed or self.mode_reason == REASON_FENCE_BREACHED:
            return  # in_fence_recovery(): triggered already
        if new:
            self.messages.append((mc.MAV_SEVERITY_NOTICE, f"{fence_names(new)} breached"))
            action = fence.action
            if action in (FENCE_ACTION_RTL, FENCE_ACTION_AUTOLAND_OR_RTL):
                self._enter_mode(mc.PLANE_MODE_RTL, now, REASON_FENCE_BREACHED)
            elif action in (FENCE_ACTION_GUIDED, FENCE_ACTION_GUIDED_THR_PASS):
                self._enter_mode(mc.PLANE_MODE_GUIDED, now, REASON_FENCE_BREACHED)
                north, east, alt = fence.return_point()
                self.set_guided_wp(Waypoint(north, east, alt))
                self.throttle_passthru = action == FENCE_ACTION_GUIDED_THR_PASS
            # Other values (2-5: Copter's and Rover's actions) are report only on Plane.
        elif orig and not fence.breaches:
            self.messages.append((mc.MAV_SEVERITY_NOTICE, "Fence breach cleared"))

    # -- modes ----------------------------------------------------------------------

    def set_guided_wp(self, wp: Waypoint) -> None:
        """``Plane::set_guided_WP()``: a new point, not yet reached, flown to directly."""
        self.waypoint = wp
        self.loiter_direction = -1 if (self.p("WP_LOITER_RAD") < 0 or wp.ccw) else 1
        self.loiter_reached = False
        self.vtol_loiter = False
        if self.state is not None and self._next_tick is not None:
            self._tick_soon()

    def _tick_soon(self) -> None:
        """Re-run navigation at the next update (a new target is not held for 0.1 s)."""
        self._next_tick = -math.inf

    def _do_set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        """``GCS_MAVLINK::_set_mode_common()`` then ``Plane::set_mode()``."""
        if not base_mode & mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if base_mode == mc.MAV_MODE_FLAG_SAFETY_ARMED:  # MAV_MODE_FLAG_DECODE_POSITION_SAFETY
                return mc.MAV_RESULT_ACCEPTED if custom_mode in (0, 1) else mc.MAV_RESULT_DENIED
            return mc.MAV_RESULT_DENIED
        if custom_mode not in KNOWN_MODES:
            return mc.MAV_RESULT_FAILED
        self._enter_mode(custom_mode, now, REASON_GCS_COMMAND)
        return mc.MAV_RESULT_ACCEPTED

    def _enter_mode(self, mode: int, now: float, reason: str) -> None:
        """``Plane::set_mode()`` + ``Mode::enter()`` + the mode's ``_enter()``."""
        if mode == self.mode:
            return  # "don't switch modes if we are already in the correct mode"
        if self.fence.breaches:
            self._recovery_until = now + FENCE_MANUAL_RECOVERY_S  # manual_recovery_start()
        self.previous_mode, self.mode, self.mode_reason = self.mode, mode, reason
        self.mode_changes += 1
        self._forced_roll = None
        self.loiter_reached = False
        self.vtol_loiter = False
        self.throttle_passthru = False
        self.guided_radius = 0.0
        self._reset_demands()
        here = self.state
        if here is not None:
            if mode in (mc.PLANE_MODE_GUIDED, mc.PLANE_MODE_LOITER):
                self.set_guided_wp(Waypoint(here.north, here.east, here.altitude))
            elif mode == mc.PLANE_MODE_RTL:
                alt = self.p("RTL_ALTITUDE")
                self.set_guided_wp(Waypoint(0.0, 0.0, here.altitude if alt < 0 else alt))
        if mode == mc.PLANE_MODE_AUTO:  # no mission: AP_Mission completes at once
            self.messages.append((mc.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL"))
            self._enter_mode(mc.PLANE_MODE_RTL, now, REASON_MISSION_END)
            return
        self._tick_soon()
