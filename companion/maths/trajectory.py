"""Rollout of the discrete kinematic model (1) over a horizon, with its Jacobian.

Controls are packed as ``z = [a_0 .. a_{H-1}, phi_0 .. phi_{H-1}]``. The rollout
returns the positions ``p_0 .. p_{H+1}`` (``p_1`` does not depend on any control:
(1) moves the UAV with the current speed and course; ``u_j`` first shows in
``p_{j+2}``), the speeds and courses ``v_0..v_H``, ``theta_0..theta_H``, and
forward-mode derivatives of positions, speeds and courses wrt ``z``.
:func:`arc_points` samples the arcs flown between waypoints (with their Jacobian);
:func:`rollout_batch` and :func:`arc_batch` do the same for many plans at once.

``model`` (``guidance.model``) picks the step: ``paper``, (1) as printed, or ``exact``,
the bank and acceleration held over each step (:mod:`companion.maths.arcs`: ``u_j``
moves ``p_{j+1}``, and the arcs end on the waypoints). With a ``wind`` estimate (the
velocity it blows towards, n/e m/s) speeds and courses are air-relative (the speed
limits are airspeed limits) and every position drifts by ``wind * t``; zero wind is
the ground-relative model exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from companion.maths.arcs import exact_arcs, exact_rollout
from companion.maths.exact_step import G
from companion.maths.models import air_relative, kinematics
from companion.types import FloatArray, UAVState, VehicleLimits

#: The planner's step (``guidance.model``): (1) as printed, or bank and acceleration
#: held over the step.
Model = Literal["paper", "exact"]
Wind = tuple[float, float]
NO_WIND: Wind = (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Rollout:
    """A plan rolled out in the planner's ``model`` and ``wind`` (speeds and courses
    air-relative in a wind), with forward-mode derivatives wrt the packed controls."""

    positions: FloatArray  # (H+2, 2): p_0 .. p_{H+1}
    speeds: FloatArray  # (H+1,)
    courses: FloatArray  # (H+1,)
    d_positions: FloatArray | None  # (H+2, 2, 2H)
    d_speeds: FloatArray | None  # (H+1, 2H)
    d_courses: FloatArray | None  # (H+1, 2H)
    model: Model = "paper"
    limits: VehicleLimits | None = None  # the speed limits of the exact model's arcs
    wind: Wind = NO_WIND


def _drift(wind: Wind, times: NDArray[np.floating[Any]]) -> FloatArray:
    """``wind * t`` for time offsets of any shape: (*times.shape, 2)."""
    return np.multiply.outer(times, np.asarray(wind, dtype=float))


def rollout(
    s0: UAVState, z: FloatArray, dt: float, limits: VehicleLimits, jacobian: bool = True,
    model: Model = "paper", wind: Wind = NO_WIND,
) -> Rollout:
    """Apply the H controls in ``z`` to the planner's model from the ground state ``s0``
    in the ``wind`` (speeds and courses air-relative, positions ground)."""
    air = air_relative(s0, wind)
    if model == "exact":
        h = z.shape[0] // 2
        pos, v, th, dpos, dv, dth = exact_rollout(air.north, air.east, air.speed, air.course,
                                                  z[:h], z[h:], dt, limits.speed_min,
                                                  limits.speed_max, jacobian)
        positions = np.stack([pos.real, pos.imag], axis=-1)
        d_positions = None if dpos is None else np.stack([dpos.real, dpos.imag], axis=1)
        ro = Rollout(positions, v, th, d_positions, dv, dth, "exact", limits, wind)
    else:
        ro = _paper_rollout(air, z, dt, limits, jacobian)
    if wind != NO_WIND:
        ro.positions[...] += _drift(wind, np.arange(ro.positions.shape[0]) * dt)
        ro = Rollout(ro.positions, ro.speeds, ro.courses, ro.d_positions, ro.d_speeds,
                     ro.d_courses, model, limits, wind)
    return ro


def _paper_rollout(
    s0: UAVState, z: FloatArray, dt: float, limits: VehicleLimits, jacobian: bool
) -> Rollout:
    """Model (1) as printed. Only the speed clamp is sequential (a scalar loop); courses,
    positions and the forward-mode derivatives are running sums over the steps."""
    h = z.shape[0] // 2
    accel = z[:h]
    tan_bank = np.tan(z[h:])
    lo, hi = limits.speed_min, limits.speed_max
    speeds = [max(s0.speed, 1e-3)]
    free = [False] * h
    for j, a in enumerate(accel.tolist()):
        vn = speeds[j] + a * dt
        if lo < vn < hi:
            free[j] = True
            speeds.append(vn)
        else:
            speeds.append(min(max(vn, lo), hi))  # clamped: locally flat (dv stays 0)
    v = np.array(speeds)
    turn = G * dt * tan_bank / v[:h]
    th = np.cumsum(np.concatenate([[s0.course], turn]))
    c, sn = np.cos(th), np.sin(th)
    pos = np.empty((h + 2, 2))
    pos[:, 0] = np.cumsum(np.concatenate([[s0.north], v * dt * c]))
    pos[:, 1] = np.cumsum(np.concatenate([[s0.east], v * dt * sn]))
    if not jacobian:
        return Rollout(pos, v, th, None, None, None)
    n = 2 * h
    dv = np.zeros((h + 1, n))
    for j in range(h):
        if free[j]:
            dv[j + 1] = dv[j]
            dv[j + 1, j] += dt
    dturn = -(turn / v[:h])[:, None] * dv[:h]
    dturn[np.arange(h), h + np.arange(h)] += G * dt * (1.0 + tan_bank * tan_bank) / v[:h]
    dth = np.zeros((h + 1, n))
    dth[1:] = np.cumsum(dturn, axis=0)
    dpos = np.zeros((h + 2, 2, n))
    dpos[1:, 0] = np.cumsum(dt * (c[:, None] * dv - (v * sn)[:, None] * dth), axis=0)
    dpos[1:, 1] = np.cumsum(dt * (sn[:, None] * dv + (v * c)[:, None] * dth), axis=0)
    return Rollout(pos, v, th, dpos, dv, dth)


@dataclass(frozen=True, slots=True)
class ArcPoints:
    """Points flown between waypoints: ``per_step`` per step j = 0..H, at ``t + times``."""

    points: FloatArray  # (H+1, M, 2)
    times: FloatArray  # (H+1, M): offsets from the decision time
    d_points: FloatArray | None  # (H+1, M, 2, 2H)


@lru_cache(maxsize=32)
def _arc_grid(h: int, per_step: int, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``s = T m / M`` (M,), ``s^2 / 2T`` (M,) and the time offsets (H+1, M)."""
    m = np.arange(1, per_step + 1) / per_step * dt
    times = np.arange(h + 1)[:, None] * dt + m[None, :]
    for a in (m, times):
        a.setflags(write=False)
    half_sq = 0.5 * m * m / dt
    half_sq.setflags(write=False)
    return m, half_sq, times


def _sinc(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``sin(x)/x`` and its derivative (series near 0)."""
    small = np.abs(x) < 1e-3
    xs = np.where(small, 1.0, x)
    f = np.where(small, 1.0 - x * x / 6.0, np.sin(x) / xs)
    return f, np.where(small, x * (x * x / 30.0 - 1.0 / 3.0), (np.cos(x) - f) / xs)


def arc_points(ro: Rollout, z: FloatArray, dt: float, per_step: int,
               jacobian: bool = True) -> ArcPoints:
    """Points on the path flown over each step j = 0..H at ``s = T m / M``, m = 1..M, in
    the rollout's model and wind: for ``exact`` the model's own steps cut short at ``s``
    (they end on the waypoints), for ``paper`` :func:`paper_arc_points`."""
    if ro.model == "exact":
        assert ro.limits is not None
        h = z.shape[0] // 2
        m, _, times = _arc_grid(h, per_step, dt)
        pos = ro.positions[:, 0] + 1j * ro.positions[:, 1] - (
            _drift(ro.wind, np.arange(h + 2) * dt) @ np.array([1.0, 1j]))
        derivs = None
        if jacobian:
            assert ro.d_positions is not None and ro.d_speeds is not None
            assert ro.d_courses is not None
            derivs = (ro.d_positions[:, 0] + 1j * ro.d_positions[:, 1], ro.d_speeds,
                      ro.d_courses)
        pts, dpts = exact_arcs(pos, ro.speeds, ro.courses, z[:h], z[h:], m,
                               ro.limits.speed_min, ro.limits.speed_max, derivs)
        points = np.stack([pts.real, pts.imag], axis=-1)
        if ro.wind != NO_WIND:
            points += _drift(ro.wind, times)
        d_points = None if dpts is None else np.stack([dpts.real, dpts.imag], axis=2)
        return ArcPoints(points, times, d_points)
    arcs = paper_arc_points(ro, z, dt, per_step, jacobian)
    if ro.wind != NO_WIND:
        arcs.points[...] += _drift(ro.wind, arcs.times)
    return arcs


def paper_arc_points(ro: Rollout, z: FloatArray, dt: float, per_step: int,
                     jacobian: bool = True) -> ArcPoints:
    """Points on the path flown over each step j = 0..H with the bank ``phi_j`` applied at
    once and held (``phi_H = 0``: the last step is level), the speed ramping from (1)'s
    ``v_j`` to ``v_{j+1}`` (as GUIDED_CHANGE_SPEED makes it), from the current position:
    at ``s = T m / M``, m = 1..M,

        q_j + d(s) sinc(w s / 2) (cos, sin)(psi_j + w s / 2),

    ``d(s) = v_j s + (v_{j+1} - v_j) s^2 / 2T`` the distance flown, ``w = g tan(phi_j) /
    vbar_j`` the turn rate at the step's mean speed, ``psi_j`` and ``q_j`` the course and
    position where the previous step's arc ends (``psi_0 = theta_0``, ``q_0 = p_0``).

    This is the continuous form of (1) as the vehicle flies it: (1)'s straight steps lag
    behind it (``p_1`` is straight ahead whatever ``u_0``). Exact for a constant speed;
    with a speed change the turn rate's variation over the step is neglected (a few
    tenths of a metre over a 6 s horizon at full acceleration and bank).
    Jacobians wrt ``z`` from the rollout's forward-mode speed derivatives.
    (Positions are complex numbers ``north + i east`` inside: half the operations.)
    """
    h = z.shape[0] // 2
    m, half_sq, times = _arc_grid(h, per_step, dt)  # (M,), (M,), (H+1, M)
    tb = np.zeros(h + 1)
    tb[:h] = np.tan(z[h:])
    v0 = ro.speeds
    v1 = np.append(v0[1:], v0[-1])  # the speed at each step's end
    vbar = 0.5 * (v0 + v1)
    w = G * tb / vbar
    psi = ro.courses[0] + np.concatenate([[0.0], np.cumsum(w[:-1] * dt)])
    half = np.multiply.outer(0.5 * w, m)  # (H+1, M)
    sc, dsc = _sinc(half)
    dist = np.multiply.outer(v0, m) + np.multiply.outer(v1 - v0, half_sq)
    length = dist * sc
    turn = np.exp(1j * (psi[:, None] + half))
    steps = length * turn  # (H+1, M), from q_j
    starts = np.cumsum(np.concatenate([[complex(*ro.positions[0])], steps[:-1, -1]]))
    pts = starts[:, None] + steps
    points = np.empty((h + 1, per_step, 2))
    points[..., 0], points[..., 1] = pts.real, pts.imag
    if not jacobian:
        return ArcPoints(points, times, None)
    assert ro.d_speeds is not None
    n = 2 * h
    dv0 = ro.d_speeds  # (H+1, n)
    dv1 = np.vstack([dv0[1:], dv0[-1:]])
    dw = -(w / vbar)[:, None] * (0.5 * (dv0 + dv1))
    dw[np.arange(h), h + np.arange(h)] += G * (1.0 + tb[:h] * tb[:h]) / vbar[:h]
    dpsi0 = np.vstack([np.zeros((1, n)), np.cumsum(dw[:-1] * dt, axis=0)])
    dhalf = 0.5 * m[None, :, None] * dw[:, None, :]  # (H+1, M, n)
    ddist = (m[None, :, None] * dv0[:, None, :]
             + half_sq[None, :, None] * (dv1 - dv0)[:, None, :])
    dlen = ddist * sc[..., None] + (dist * dsc)[..., None] * dhalf
    dpsi = dpsi0[:, None, :] + dhalf
    dsteps = turn[..., None] * (dlen + 1j * length[..., None] * dpsi)
    dstarts = np.cumsum(np.concatenate([np.zeros((1, n)), dsteps[:-1, -1]]), axis=0)
    dpts = dstarts[:, None] + dsteps
    d_points = np.empty((h + 1, per_step, 2, n))
    d_points[..., 0, :], d_points[..., 1, :] = dpts.real, dpts.imag
    return ArcPoints(points, times, d_points)


def rollout_batch(
    s0: UAVState, accel: FloatArray, bank: FloatArray, dt: float, limits: VehicleLimits,
    model: Model = "paper", wind: Wind = NO_WIND,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`rollout` (no Jacobian) of plans ``accel``, ``bank`` of shape (P, H) at once:
    positions (P, H+2, 2), speeds and courses (P, H+1)."""
    p, h = accel.shape
    air = air_relative(s0, wind)
    pos = np.empty((p, h + 2, 2))
    v = np.empty((p, h + 1))
    th = np.empty((p, h + 1))
    pos[:, 0] = (air.north, air.east)
    v[:, 0] = max(air.speed, 1e-3)
    th[:, 0] = air.course
    for j in range(h + 1):
        a = accel[:, j] if j < h else 0.0
        phi = bank[:, j] if j < h else 0.0
        n, e, vn, tn = kinematics(pos[:, j, 0], pos[:, j, 1], v[:, j], th[:, j], a, phi, dt,
                                  limits, model, wind)
        pos[:, j + 1, 0], pos[:, j + 1, 1] = n, e
        if j < h:
            v[:, j + 1], th[:, j + 1] = vn, tn
    return pos, v, th


def arc_batch(positions: FloatArray, speeds: FloatArray, courses: FloatArray,
              bank: FloatArray, dt: float, per_step: int, *, accel: FloatArray | None = None,
              limits: VehicleLimits | None = None, model: Model = "paper",
              wind: Wind = NO_WIND) -> tuple[FloatArray, FloatArray]:
    """:func:`arc_points` (values only) for the batch of :func:`rollout_batch`: points
    (P, H+1, M, 2) and their time offsets (H+1, M). The exact model needs the plans'
    ``accel`` and the ``limits``."""
    h = bank.shape[1]
    m = np.arange(1, per_step + 1) / per_step * dt
    times = np.arange(h + 1)[:, None] * dt + m[None, :]
    pts: NDArray[np.complex128]
    if model == "exact":
        assert accel is not None and limits is not None
        start = positions[..., 0] + 1j * positions[..., 1]
        if wind != NO_WIND:
            start = start - _drift(wind, np.arange(h + 2) * dt) @ np.array([1.0, 1j])
        pts, _ = exact_arcs(start, speeds, courses, accel, bank, m, limits.speed_min,
                            limits.speed_max)
    else:
        pts = _paper_arc_batch(positions, speeds, courses, bank, dt, m)
    out = np.empty((*pts.shape, 2))
    out[..., 0], out[..., 1] = pts.real, pts.imag
    if wind != NO_WIND:
        out += _drift(wind, times)
    return out, times


def _paper_arc_batch(positions: FloatArray, speeds: FloatArray, courses: FloatArray,
                     bank: FloatArray, dt: float, m: FloatArray) -> NDArray[np.complex128]:
    """:func:`paper_arc_points` (values only, complex) for a batch of (1)'s rollouts."""
    p = bank.shape[0]
    tb = np.concatenate([np.tan(bank), np.zeros((p, 1))], axis=1)  # (P, H+1)
    v1 = np.concatenate([speeds[:, 1:], speeds[:, -1:]], axis=1)
    w = G * tb / (0.5 * (speeds + v1))
    psi = courses[:, :1] + np.concatenate([np.zeros((p, 1)), np.cumsum(w[:, :-1] * dt, axis=1)],
                                          axis=1)
    half = 0.5 * w[..., None] * m
    sc, _ = _sinc(half)
    dist = speeds[..., None] * m + (v1 - speeds)[..., None] * (0.5 * m * m / dt)
    steps = dist * sc * np.exp(1j * (psi[..., None] + half))  # (P, H+1, M)
    starts = positions[:, 0, 0] + 1j * positions[:, 0, 1]
    starts = starts[:, None] + np.concatenate(
        [np.zeros((p, 1)), np.cumsum(steps[:, :-1, -1], axis=1)], axis=1)
    pts: NDArray[np.complex128] = starts[..., None] + steps
    return pts
