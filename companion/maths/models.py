"""Motion and measurement models of the paper.

- UAV kinematics (1): ``x += v T cos(theta)``, ``y += v T sin(theta)``,
  ``v = clamp(v + a T)``, ``theta += g T tan(phi) / v`` (x north, y east, theta
  clockwise from north, bank positive = turn right); the planner's exact alternative
  is in :mod:`companion.maths.arcs`, and :func:`air_relative` gives the air-relative
  state the planner uses in a wind.
- Target constant-velocity model (2)-(3) with white-acceleration noise.
- Radar range/bearing model (4)-(6) with range-proportional standard deviations.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from companion.maths.angles import wrap_pi
from companion.maths.arcs import exact_steps
from companion.maths.exact_step import G
from companion.types import Control, FloatArray, UAVState, VehicleLimits


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def clamp_control(u: Control, limits: VehicleLimits) -> Control:
    """The control projected onto the vehicle limits (NaN maps to 0)."""
    a = 0.0 if not math.isfinite(u.accel) else u.accel
    phi = 0.0 if not math.isfinite(u.bank) else u.bank
    return Control(
        accel=clamp(a, -limits.accel_max, limits.accel_max),
        bank=clamp(phi, -limits.bank_max, limits.bank_max),
    )


def uav_step(s: UAVState, u: Control, dt: float, limits: VehicleLimits) -> UAVState:
    """One step of the discrete kinematic model (1), the course wrapped to (-pi, pi]."""
    north, east, speed, course = kinematics(s.north, s.east, s.speed, s.course,
                                            u.accel, u.bank, dt, limits)
    return UAVState(float(north), float(east), float(speed), wrap_pi(float(course)))


def air_relative(s: UAVState, wind: tuple[float, float]) -> UAVState:
    """The state with airspeed and heading for speed and course: ground velocity less the
    wind (the velocity it blows towards, n/e m/s); ``s`` itself in zero wind."""
    if wind[0] == 0.0 and wind[1] == 0.0:
        return s
    vn = s.speed * math.cos(s.course) - wind[0]
    ve = s.speed * math.sin(s.course) - wind[1]
    return UAVState(s.north, s.east, math.hypot(vn, ve), math.atan2(ve, vn))


def kinematics(
    north: ArrayLike, east: ArrayLike, speed: ArrayLike, course: ArrayLike,
    accel: ArrayLike, bank: ArrayLike, dt: float, limits: VehicleLimits,
    model: str = "paper", wind: tuple[float, float] = (0.0, 0.0),
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Model (1), once: ``(north, east, speed, course)`` one step ``dt`` on under the
    control ``(accel, bank)``, for floats or broadcasting arrays (e.g. one state under
    a grid of controls). The speed is clamped to the limits and floored at 1 mm/s in
    the turn; the course is not wrapped. ``model="exact"`` holds the control over the
    step (:func:`companion.maths.arcs.exact_steps`); with a ``wind``, speed and course are
    air-relative and the position drifts by ``wind * dt``."""
    if model == "exact":
        st = exact_steps(np.maximum(speed, 1e-3), accel, np.multiply(G, np.tan(bank)), dt,
                         limits.speed_min, limits.speed_max, grad=False)
        d = np.exp(1j * np.asarray(course, dtype=float)) * st.move
        return (np.add(north, d.real + wind[0] * dt), np.add(east, d.imag + wind[1] * dt),
                st.speed, np.add(course, st.turn))
    if wind[0] != 0.0 or wind[1] != 0.0:
        n, e, v, th = kinematics(north, east, speed, course, accel, bank, dt, limits)
        return np.add(n, wind[0] * dt), np.add(e, wind[1] * dt), v, th
    return (
        np.add(north, np.multiply(np.multiply(speed, dt), np.cos(course))),
        np.add(east, np.multiply(np.multiply(speed, dt), np.sin(course))),
        np.clip(np.add(speed, np.multiply(accel, dt)), limits.speed_min, limits.speed_max),
        np.add(course, np.multiply(G * dt, np.tan(bank)) / np.maximum(speed, 1e-3)),
    )


def cv_transition(dt: float) -> FloatArray:
    """State transition matrix A of (3) for the state (n, e, vn, ve)."""
    a = np.eye(4)
    a[0, 2] = a[1, 3] = dt
    return a


def cv_process_noise(dt: float, q: float) -> FloatArray:
    """Q of (2): white acceleration of std ``q`` (m/s^2) per axis, discretised over ``dt``.

    Per axis ``q^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` on (position, velocity).
    """
    b = q * q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    out = np.zeros((4, 4))
    out[np.ix_([0, 2], [0, 2])] = b
    out[np.ix_([1, 3], [1, 3])] = b
    return out


def polar_measurement(rel: FloatArray) -> FloatArray:
    """eta(s^o) of (5): range and bearing (clockwise from north) of a relative position."""
    n, e = float(rel[0]), float(rel[1])
    return np.array([math.hypot(n, e), wrap_pi(math.atan2(e, n))])


def measurement_std(r: float, sigma_r: float, sigma_phi: float) -> tuple[float, float]:
    """Standard deviations of range and bearing at range ``r``, eq. (6)."""
    return sigma_r * r, sigma_phi * r


def polar_jacobian(rel: FloatArray, r_floor: float = 1e-6) -> FloatArray:
    """d eta / d (target n, e): the 2x2 Jacobian of (5) wrt the target position."""
    n, e = float(rel[0]), float(rel[1])
    r2 = max(n * n + e * e, r_floor * r_floor)
    r = math.sqrt(r2)
    return np.array([[n / r, e / r], [-e / r2, n / r2]])
