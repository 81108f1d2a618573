"""An ArduPlane-like flight-mode and GUIDED command state machine (pure: no I/O, no clock).

Reproduces the semantics ArduPlane applies to a companion computer, as read from
ArduPilot's ``ArduPlane/GCS_Mavlink.cpp`` and ``mode_guided.cpp``:

* ``SET_ATTITUDE_TARGET`` is honoured only in GUIDED. ArduPlane inverts the type mask
  and forces roll when the result has the roll-rate or the attitude bit set, so
  ``0xC6`` means "roll from q; pitch and throttle to the autopilot's own controllers".
  The forced roll is held (clamped to the roll limit) until 3 s pass without a new
  setpoint; then GUIDED falls back to its own navigation, here a loiter: a constant
  bank (the turn of radius ``WP_LOITER_RAD``) about the position where the roll was
  dropped. A message, not a command: no COMMAND_ACK either way.
* ``MAV_CMD_GUIDED_CHANGE_SPEED``: FAILED outside GUIDED, DENIED for any speed type
  but airspeed, FAILED for an airspeed outside ``AIRSPEED_MIN..AIRSPEED_MAX``;
  otherwise the airspeed ramps to param2 at param3 m/s^2 (0 = as fast as possible,
  ArduPlane's 1000 m/s^2).
* ``DO_SET_MODE`` / ``SET_MODE`` with the custom-mode flag switch among the ArduPlane
  modes modelled here; a disarm in flight is refused unless forced (param2 21196).

Other modes: LOITER, RTL, AUTO (no mission) and CIRCLE loiter; MANUAL, FBWA,
STABILIZE, FBWB and CRUISE hold the wings level (there is no pilot). The machine is
driven by the caller's clock (``now`` in seconds) and its :meth:`update` returns the
bank and airspeed demands for the vehicle dynamics, which add the roll lag.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from companion.maths.models import G, clamp
from companion.mavlink import constants as mav
from companion.mavlink.messages import f32, quaternion_bank

#: Modes in which the sim circles at a constant bank.
LOITERING_MODES = frozenset(
    {mav.PLANE_MODE_LOITER, mav.PLANE_MODE_RTL, mav.PLANE_MODE_AUTO, mav.PLANE_MODE_CIRCLE}
)
#: Modes in which the sim holds the wings level.
LEVEL_MODES = frozenset(
    {mav.PLANE_MODE_MANUAL, mav.PLANE_MODE_STABILIZE, mav.PLANE_MODE_FBWA,
     mav.PLANE_MODE_FBWB, mav.PLANE_MODE_CRUISE}
)
KNOWN_MODES = LOITERING_MODES | LEVEL_MODES | {mav.PLANE_MODE_GUIDED}
#: ArduPlane's acceleration for GUIDED_CHANGE_SPEED with param3 = 0 ("at once").
INSTANT_ACCEL = 1000.0
#: param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm (ArduPilot's magic).
FORCE_DISARM_MAGIC = 21196.0



@dataclass(frozen=True, slots=True)
class Setpoint:
    """What the autopilot demands of the airframe now: bank (rad) and airspeed ramp."""

    bank: float
    airspeed: float
    accel: float
    loitering: bool = False


@dataclass(frozen=True, slots=True)
class ModeLimits:
    """The parameters the machine enforces (ArduPlane names in comments)."""

    roll_limit: float  # rad, ROLL_LIMIT_DEG
    airspeed_min: float  # m/s, AIRSPEED_MIN
    airspeed_max: float  # m/s, AIRSPEED_MAX
    airspeed_cruise: float  # m/s, AIRSPEED_CRUISE
    loiter_radius: float = 60.0  # m, WP_LOITER_RAD (ArduPlane's default)
    accel_max: float = INSTANT_ACCEL  # m/s^2 used for mode-change speed resets


def forces_roll(type_mask: int) -> bool:
    """Whether ArduPlane takes the roll from ``q`` for this SET_ATTITUDE_TARGET mask."""
    attitude_mask = (type_mask ^ 0xFF) & 0b1000_0111
    return bool(attitude_mask & 0b1000_0001) or attitude_mask == 0b1000_0000


class GuidedModeMachine:
    """Mode, arming and the GUIDED setpoints of one simulated ArduPlane.

    Starts airborne, armed, in GUIDED, flying at the cruise airspeed. ``rejected``
    counts refused inputs by reason; ``guided_timeouts`` the forced rolls dropped
    after 3 s; ``max_abs_bank`` the largest bank demand handed to the airframe.
    """

    def __init__(self, limits: ModeLimits, *, initial_airspeed: float | None = None) -> None:
        self.limits = limits
        self.mode = mav.PLANE_MODE_GUIDED
        self.armed = True
        self.rejected: Counter[str] = Counter()
        self.guided_timeouts = 0
        self.max_abs_bank = 0.0
        self.mode_changes = 0
        self._forced_roll: float | None = None
        self._forced_roll_time = -math.inf
        self._loitering = False
        self._airspeed = limits.airspeed_cruise if initial_airspeed is None else initial_airspeed
        self._accel = 0.0

    # -- inputs ---------------------------------------------------------------------

    def set_attitude_target(self, fields: Mapping[str, Any], now: float) -> bool:
        """Apply a SET_ATTITUDE_TARGET; False (and counted) when ArduPlane would ignore it."""
        if self.mode != mav.PLANE_MODE_GUIDED:
            self.rejected["attitude_not_guided"] += 1
            return False
        if not forces_roll(int(fields.get("type_mask", 0xFF))):
            self.rejected["attitude_mask_no_roll"] += 1
            return False
        q = [float(v) for v in fields.get("q", ())]
        if len(q) != 4 or not all(math.isfinite(v) for v in q) or sum(v * v for v in q) < 1e-6:
            self.rejected["attitude_bad_quaternion"] += 1
            return False
        self._forced_roll = quaternion_bank(q)
        self._forced_roll_time = now
        self._loitering = False
        return True

    def command(self, command: int, params: Sequence[float], now: float) -> int:
        """Handle a COMMAND_LONG / COMMAND_INT by id and params 1..7; return its MAV_RESULT."""
        p = list(params) + [0.0] * (7 - len(params))
        if command == mav.MAV_CMD_GUIDED_CHANGE_SPEED:
            result = self._change_speed(p[0], p[1], p[2])
        elif command == mav.MAV_CMD_DO_SET_MODE:
            result = self._do_set_mode(int(p[0]), int(p[1]), now)
        elif command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm_disarm(p[0], p[1])
        elif command == mav.MAV_CMD_DO_CHANGE_SPEED:
            result = self._do_change_speed(p[0], p[1])
        else:
            result = mav.MAV_RESULT_UNSUPPORTED
        if result != mav.MAV_RESULT_ACCEPTED:
            self.rejected[f"cmd_{command}_result_{result}"] += 1
        return result

    def set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        """SET_MODE message semantics (ArduPilot acks it with command = 11)."""
        return self._do_set_mode(base_mode, custom_mode, now)

    # -- outputs --------------------------------------------------------------------

    def update(self, now: float, speed: float) -> Setpoint:
        """The demands at time ``now`` for an airframe flying at ``speed`` m/s."""
        bank = 0.0
        if self.mode == mav.PLANE_MODE_GUIDED:
            if self._forced_roll is not None and now - self._forced_roll_time < (
                mav.GUIDED_FORCED_ROLL_TIMEOUT_S
            ):
                bank = self._forced_roll
            else:
                if self._forced_roll is not None:
                    self._forced_roll = None
                    self.guided_timeouts += 1
                    self._loitering = True
                bank = self._loiter_bank(speed) if self._loitering else 0.0
        elif self.mode in LOITERING_MODES:
            bank = self._loiter_bank(speed)
        lim = self.limits.roll_limit
        bank = clamp(bank, -lim, lim)
        self.max_abs_bank = max(self.max_abs_bank, abs(bank))
        return Setpoint(bank, self._airspeed, self._accel, loitering=self._is_loitering())

    def next_event(self) -> float:
        """Sim time at which :meth:`update`'s answer changes by itself (forced-roll expiry)."""
        if self.mode == mav.PLANE_MODE_GUIDED and self._forced_roll is not None:
            return self._forced_roll_time + mav.GUIDED_FORCED_ROLL_TIMEOUT_S
        return math.inf

    @property
    def mode_name(self) -> str:
        return mav.PLANE_MODE_NAMES.get(self.mode, f"MODE{self.mode}")

    # -- internals ------------------------------------------------------------------

    def _is_loitering(self) -> bool:
        return self.mode in LOITERING_MODES or (
            self.mode == mav.PLANE_MODE_GUIDED and self._loitering
        )

    def _loiter_bank(self, speed: float) -> float:
        """Bank of a steady right-hand turn of radius WP_LOITER_RAD at ``speed``."""
        radius = max(self.limits.loiter_radius, 1.0)
        return math.atan(max(speed, 0.0) ** 2 / (G * radius))

    def _change_speed(self, speed_type: float, airspeed: float, accel: float) -> int:
        if self.mode != mav.PLANE_MODE_GUIDED:
            return mav.MAV_RESULT_FAILED
        if int(speed_type) != mav.SPEED_TYPE_AIRSPEED:
            return mav.MAV_RESULT_DENIED
        if not (math.isfinite(airspeed) and math.isfinite(accel)):
            return mav.MAV_RESULT_DENIED
        lo, hi = f32(self.limits.airspeed_min), f32(self.limits.airspeed_max)
        if not lo <= airspeed <= hi:
            return mav.MAV_RESULT_FAILED
        self._airspeed = airspeed
        self._accel = INSTANT_ACCEL if accel == 0.0 else abs(accel)
        return mav.MAV_RESULT_ACCEPTED

    def _do_change_speed(self, speed_type: float, speed: float) -> int:
        """MAV_CMD_DO_CHANGE_SPEED: an airspeed (type 0) takes effect at once, any mode."""
        if int(speed_type) != mav.SPEED_TYPE_AIRSPEED or not math.isfinite(speed):
            return mav.MAV_RESULT_FAILED
        if speed <= 0.0:  # -1 / 0: no change, as ArduPlane
            return mav.MAV_RESULT_ACCEPTED
        self._airspeed = clamp(speed, self.limits.airspeed_min, self.limits.airspeed_max)
        self._accel = INSTANT_ACCEL
        return mav.MAV_RESULT_ACCEPTED

    def _do_set_mode(self, base_mode: int, custom_mode: int, now: float) -> int:
        if not base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mav.MAV_RESULT_UNSUPPORTED
        if custom_mode not in KNOWN_MODES:
            return mav.MAV_RESULT_FAILED
        if custom_mode == self.mode:
            return mav.MAV_RESULT_ACCEPTED  # ArduPlane: setting the current mode is a no-op
        self.mode = custom_mode
        self.mode_changes += 1
        self._forced_roll = None
        self._loitering = False
        # Entering any mode resets the speed demand to cruise (GUIDED: until a change).
        self._airspeed = self.limits.airspeed_cruise
        self._accel = self.limits.accel_max
        return mav.MAV_RESULT_ACCEPTED

    def _arm_disarm(self, arm: float, force: float) -> int:
        if arm == 1.0:
            self.armed = True
            return mav.MAV_RESULT_ACCEPTED
        if arm == 0.0:
            if force != FORCE_DISARM_MAGIC:
                return mav.MAV_RESULT_FAILED  # flying: ArduPlane refuses an unforced disarm
            self.armed = False
            return mav.MAV_RESULT_ACCEPTED
        return mav.MAV_RESULT_DENIED
