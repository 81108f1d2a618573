"""Vehicle dynamics: the continuous form of kinematic model (1), at the physics rate.

``dn/dt = v cos(theta)``, ``de/dt = v sin(theta)``, ``dtheta/dt = g tan(phi) / v``;
the speed ramps towards the commanded speed at the commanded rate (ArduPlane's
GUIDED_CHANGE_SPEED semantics) within the speed limits, and the bank follows the
command directly or through a first-order lag. Integrated with the midpoint rule at
the physics step (the planner keeps the discrete model: a realistic mismatch).
"""

from __future__ import annotations

import math

from companion.maths.angles import wrap_pi
from companion.maths.models import G, clamp
from companion.types import UAVState, VehicleLimits


class VehicleDynamics:
    """A fixed-wing UAV in coordinated, level flight at constant altitude."""

    def __init__(self, state: UAVState, limits: VehicleLimits, roll_time_constant: float = 0.0):
        self.limits = limits
        self.roll_time_constant = roll_time_constant
        self.north = state.north
        self.east = state.east
        self.speed = clamp(state.speed, limits.speed_min, limits.speed_max)
        self.course = state.course
        self.bank = 0.0
        self.bank_command = 0.0
        self.speed_target = self.speed
        self.speed_rate = 0.0

    @property
    def state(self) -> UAVState:
        return UAVState(self.north, self.east, self.speed, self.course)

    def command_bank(self, bank: float) -> float:
        """Set the demanded bank (clamped to the roll limit); returns what was accepted."""
        lim = self.limits.bank_max
        self.bank_command = clamp(bank if math.isfinite(bank) else 0.0, -lim, lim)
        return self.bank_command

    def command_speed(self, target: float, rate: float) -> None:
        """Ramp the speed to ``target`` (clamped to limits) at ``rate`` m/s^2 (0 = at once... no:
        0 = hold the current speed)."""
        self.speed_target = clamp(target, self.limits.speed_min, self.limits.speed_max)
        self.speed_rate = min(abs(rate), self.limits.accel_max)

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds."""
        if self.roll_time_constant > 0.0:
            alpha = 1.0 - math.exp(-dt / self.roll_time_constant)
            self.bank += alpha * (self.bank_command - self.bank)
        else:
            self.bank = self.bank_command
        dv = self.speed_target - self.speed
        max_dv = self.speed_rate * dt
        new_speed = self.speed + clamp(dv, -max_dv, max_dv)
        v_mid = 0.5 * (self.speed + new_speed)
        rate = G * math.tan(self.bank) / max(v_mid, 1e-3)
        th_mid = self.course + 0.5 * rate * dt
        self.north += v_mid * dt * math.cos(th_mid)
        self.east += v_mid * dt * math.sin(th_mid)
        self.course = wrap_pi(self.course + rate * dt)
        self.speed = new_speed
