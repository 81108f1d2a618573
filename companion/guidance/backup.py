"""ArduPlane's own fallback, simulated: the backup trajectory the shield verifies.

If the companion falls silent after sending a bank, ArduPlane flies (ArduPilot/ardupilot):

1. the forced roll for as long as SET_ATTITUDE_TARGET keeps arriving, then 3 s more:
   ``ModeGuided::update()`` (ArduPlane/mode_guided.cpp) holds ``guided_state.forced_rpy_cd``
   while ``millis() - guided_state.last_forced_rpy_ms < 3000``;
2. then ``calc_nav_roll()``: ``Plane::update_loiter()`` -> ``AP_L1_Control::update_loiter()``
   flies to the guided waypoint C and circles it at WP_LOITER_RAD (ArduPlane 4.1 has no
   ``ModeGuided::active_radius_m``, so DO_REPOSITION's radius is ignored), the bank capped
   by ROLL_LIMIT_DEG and ``Plane::update_load_factor()``.

The roll follows the roll controller's first-order response (RLL2SRV_TCONST, rate limit
RLL2SRV_RMAX): :func:`roll_step`, the one roll model the planner can share. The wind
drifts the aircraft; L1 steers the ground track, so the orbit is a circle over the ground
flown at up to ``(V + W)^2 / (g tan phi_cap)`` (:func:`effective_radius`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.maths.exact_step import G
from companion.maths.models import clamp
from companion.types import FloatArray, UAVState

__all__ = ["Backup", "BackupModel", "RollModel", "effective_radius", "l1_loiter_accel",
           "roll_step", "simulate_backup"]

#: ``ModeGuided::update()``: the forced roll is held this long after the last setpoint (s).
FORCED_ROLL_HOLD_S = 3.0
#: Capturing the loiter with C this far behind (|Nu|, rad), the side L1 turns to depends
#: on a few degrees of course (``_prevent_indecision()`` only latches it once chosen):
#: such a backup is not verified (it ends incomplete).
AMBIGUOUS_NU = 0.8 * math.pi


@dataclass(frozen=True, slots=True)
class RollModel:
    """ArduPlane's roll response: time constant RLL2SRV_TCONST (s) and rate limit
    RLL2SRV_RMAX (rad/s, 0 = none); ArduPlane's defaults 0.5 s and 0."""

    tau_s: float = 0.5
    rate_max: float = 0.0


@dataclass(frozen=True, slots=True)
class BackupModel:
    """How the backup is simulated: roll response, L1 tuning (NAVL1_PERIOD 17 s and
    NAVL1_DAMPING 0.75, ArduPlane's defaults), step (s), and the time limit (s) within
    which the loiter must be captured and one orbit flown."""

    roll: RollModel = RollModel()
    l1_period_s: float = 17.0
    l1_damping: float = 0.75
    dt_s: float = 0.1
    max_time_s: float = 150.0


@dataclass(frozen=True, slots=True)
class Backup:
    """A simulated backup: times (s from the decision), ground positions (n, 2), banks,
    and whether it captured the loiter and flew one orbit about it."""

    t: FloatArray
    xy: FloatArray
    bank: FloatArray
    complete: bool

    def bank_at(self, dt: float) -> float:
        """The bank ``dt`` seconds into the backup (the last one past its end)."""
        i = int(np.searchsorted(self.t, dt))
        return float(self.bank[min(i, len(self.bank) - 1)])


def roll_step(bank: float, command: float, dt: float, roll: RollModel) -> float:
    """The bank after ``dt``: first order towards ``command`` with RLL2SRV_TCONST, the
    step capped by RLL2SRV_RMAX (the roll controller's response)."""
    step = (1.0 - math.exp(-dt / max(roll.tau_s, 1e-6))) * (command - bank)
    if roll.rate_max > 0.0:
        cap = roll.rate_max * dt
        step = clamp(step, -cap, cap)
    return bank + step


def effective_radius(wp_loiter_rad: float, airspeed: float, wind: tuple[float, float],
                     bank_cap: float) -> float:
    """The radius ArduPlane can hold: WP_LOITER_RAD, never less than the downwind turn
    radius ``(V + W)^2 / (g tan phi_cap)``."""
    ground_max = airspeed + math.hypot(*wind)
    return max(abs(wp_loiter_rad), ground_max * ground_max / (G * math.tan(bank_cap)))


def l1_loiter_accel(rn: float, re: float, vn: float, ve: float, radius: float,
                    direction: int, period: float, damping: float,
                    ) -> tuple[float, bool, float]:
    """``AP_L1_Control::update_loiter()``'s lateral acceleration (m/s^2, + = right),
    whether it flies the circle law (``_WPcircle``) and the capture angle Nu before its
    +-pi/2 limit (near +-pi the turn's side flips on a small error), for
    the aircraft at offset (rn, re) from the centre with ground velocity (vn, ve):
    the L1 capture law outside the circle, the PD circle law on it, switched where they
    cross. ``direction`` +1 = clockwise."""
    omega = 2.0 * math.pi / period
    kx, kv = omega * omega, 2.0 * damping * omega
    k_l1 = 4.0 * damping * damping
    gs = max(math.hypot(vn, ve), 1.0)
    l1_dist = damping * period * gs / math.pi
    dist = math.hypot(rn, re)
    if dist > 0.1:
        un, ue = rn / dist, re / dist
    else:
        un, ue = (vn / gs, ve / gs)
    xtrack_vel_cap = un * ve - ue * vn  # A_air_unit % groundspeed
    ltrack_vel_cap = -(vn * un + ve * ue)
    nu_raw = math.atan2(xtrack_vel_cap, ltrack_vel_cap)
    nu = clamp(nu_raw, -0.5 * math.pi, 0.5 * math.pi)
    acc_cap = k_l1 * gs * gs / l1_dist * math.sin(nu)
    xtrack_err = dist - radius
    pd = xtrack_err * kx - ltrack_vel_cap * kv
    vel_tangent = xtrack_vel_cap * direction
    if ltrack_vel_cap < 0.0 and vel_tangent < 0.0:
        pd = max(pd, 0.0)
    ctr = vel_tangent * vel_tangent / max(0.5 * radius, radius + xtrack_err)
    acc_circ = direction * (pd + ctr)
    if xtrack_err > 0.0 and direction * acc_cap < direction * acc_circ:
        return acc_cap, False, nu_raw
    return acc_circ, True, nu_raw


def simulate_backup(
    uav: UAVState, bank: float, airspeed: float, wind: tuple[float, float],
    command: float, hold_s: float, centre: tuple[float, float], radius: float,
    bank_cap: float, model: BackupModel, direction: int = 1,
) -> Backup:
    """ArduPlane's fallback from the ground state ``uav`` with bank ``bank``: the bank
    ``command`` held for ``hold_s`` (the decision period plus the 3 s lapse, or the lapse
    alone), then the L1 loiter about ``centre`` at ``radius``, until one full orbit after
    capture (``complete``: a full turn about C and at least one downwind-circle lap time)
    or ``model.max_time_s``. ``airspeed`` is held (TECS lag is the
    margin's); the course is integrated from the air-relative heading plus the wind."""
    dt = model.dt_s
    wn, we = wind
    an = uav.speed * math.cos(uav.course) - wn
    ae = uav.speed * math.sin(uav.course) - we
    psi = math.atan2(ae, an)
    v = max(airspeed, 1.0)
    n, e = uav.north, uav.east
    cn, ce = centre
    roll, period, damping = model.roll, model.l1_period_s, model.l1_damping
    steps = int(model.max_time_s / dt)
    ts, xs, ys, bs = [0.0], [n], [e], [bank]
    # One orbit: a full turn about C, and no sooner than the lap time of the circle the
    # bank cap allows downwind, flown at the slowest ground speed (an overshooting
    # first lap passes near C and sweeps the angle early).
    lap_s = 2.0 * math.pi * effective_radius(radius, v, wind, bank_cap) / max(
        v - math.hypot(wn, we), 1.0)
    captured, swept, last_angle, captured_at = False, 0.0, 0.0, 0.0
    complete = False
    for k in range(1, steps + 1):
        t = k * dt
        gn, ge = v * math.cos(psi) + wn, v * math.sin(psi) + we
        circling = False
        if t <= hold_s + 1e-9:
            demand = command
        else:
            acc, circling, nu = l1_loiter_accel(n - cn, e - ce, gn, ge, radius, direction,
                                                period, damping)
            if not circling and abs(nu) > AMBIGUOUS_NU:
                break  # C behind: ArduPlane may turn either way, not a verifiable backup
            demand = math.atan(acc / G)
        demand = clamp(demand, -bank_cap, bank_cap)
        bank = roll_step(bank, demand, dt, roll)
        psi += G * math.tan(bank) / v * dt
        n += (v * math.cos(psi) + wn) * dt
        e += (v * math.sin(psi) + we) * dt
        ts.append(t)
        xs.append(n)
        ys.append(e)
        bs.append(bank)
        if t <= hold_s:
            continue
        angle = math.atan2(e - ce, n - cn)
        if not captured:
            if circling:
                captured, last_angle, captured_at = True, angle, t
            continue
        swept += abs(math.remainder(angle - last_angle, 2.0 * math.pi))
        last_angle = angle
        if swept >= 2.0 * math.pi and t - captured_at >= lap_s:
            complete = True
            break
    return Backup(np.asarray(ts), np.column_stack((xs, ys)), np.asarray(bs), complete)
