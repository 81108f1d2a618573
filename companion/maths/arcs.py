"""The exact planner model: constant bank and constant acceleration over each step.

Over a step of length ``tau`` the bank ``phi`` and the acceleration ``a`` are held, so
the control acts at once on ``[t, t + tau]`` (model (1) as printed lets a bank act one
step late). With ``b = g tan(phi)`` and the speed ``v(s) = v0 + a s`` (held at the
speed limit once it reaches it: ArduPlane ramps the airspeed demand of a
GUIDED_CHANGE_SPEED at its acceleration, ``ModeGuided::handle_change_airspeed()`` and
``Plane::calc_airspeed_errors()``),

    theta(s) = theta0 + b l(s),   l(s) = int_0^s du / v(u) = ln(1 + a s / v0) / a,

and with ``l`` as the variable (``ds = v dl``, ``v(l) = v0 e^{a l}``) the displacement
has a closed form, in complex ``north + i east``:

    int_0^tau v e^{i theta} ds = e^{i theta0} v0^2 L phi1((2a + i b) L),   L = l(tau),

``phi1(w) = (e^w - 1) / w`` (a logarithmic spiral; for ``a = 0`` the circular arc
``v0 tau sinc(b tau / 2 v0) e^{i b tau / 2 v0}``, for ``b = 0`` too the straight step).
``phi1`` and ``ln(1 + x) / x`` are entire, so the value and its partial derivatives are
finite and smooth through straight, constant-speed flight (evaluated by series there).
A step that reaches the speed limit is a ramp then a constant-speed arc.

:func:`exact_steps` evaluates steps for arrays of ``(v0, a, b, tau)`` with the partial
derivatives wrt ``(v0, a, b)`` that the rollout's forward-mode Jacobian and the
adjoint pass chain together; :func:`companion.maths.exact_step.exact_step` is the same
for one step in plain floats (the scalar passes, and the compiled kernels);
:func:`exact_rollout` chains steps over a horizon and
:func:`exact_arcs` samples points inside them (the steps cut short).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.maths.exact_step import LOG_SERIES, PHI_SERIES, G, exact_step
from companion.types import FloatArray

ComplexArray = NDArray[np.complex128]


def phi1(w: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    """``(e^w - 1) / w`` and its derivative ``(e^w - phi1(w)) / w``, series near 0."""
    x, y = w.real, w.imag
    em1 = np.expm1(x) * np.cos(y) - 2.0 * np.sin(0.5 * y) ** 2 + 1j * np.exp(x) * np.sin(y)
    small = np.abs(w) < PHI_SERIES
    ws = np.where(small, 1.0, w)
    f = np.where(small, 1.0 + w * (1 / 2 + w * (1 / 6 + w * (1 / 24 + w * (1 / 120
                                                                        + w / 720)))), em1 / ws)
    df = np.where(small, 0.5 + w * (1 / 3 + w * (1 / 8 + w * (1 / 30 + w * (1 / 144 + w / 840)))),
                  (em1 + 1.0 - f) / ws)
    return f, df


def log_ratio(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``ln(1 + x) / x`` and its derivative, series near 0 (``x > -1``)."""
    small = np.abs(x) < LOG_SERIES
    xs = np.where(small, 1.0, x)
    lp = np.log1p(np.where(small, 0.0, x))
    f = np.where(small, 1.0 - x * (1 / 2 - x * (1 / 3 - x / 4)), lp / xs)
    df = np.where(small, -0.5 + x * (2 / 3 - x * (3 / 4 - 4 * x / 5)),
                  (xs / (1.0 + xs) - lp) / (xs * xs))
    return f, df


@dataclass(frozen=True, slots=True)
class Steps:
    """Steps of the exact model: the displacement in the frame of the start course
    (rotate by ``e^{i theta0}``), the course change and the end speed; with partial
    derivatives wrt ``(v0, a, b)`` on a last axis of length 3 (or None)."""

    move: ComplexArray
    turn: FloatArray
    speed: FloatArray
    d_move: ComplexArray | None
    d_turn: FloatArray | None
    d_speed: FloatArray | None


def next_speed(v0: float, a: float, tau: float, lo: float, hi: float) -> float:
    """The end speed of an exact step (what :func:`exact_steps` computes, for one float):
    the ramp ``v0 + a tau`` stops at the limit it heads for; a speed already beyond that
    limit is held."""
    if (a > 0.0 and v0 >= hi) or (a < 0.0 and v0 <= lo):
        return v0
    v1 = v0 + a * tau
    return hi if a > 0.0 and v1 > hi else lo if a < 0.0 and v1 < lo else v1


def exact_steps(
    v0: ArrayLike, a: ArrayLike, b: ArrayLike, tau: ArrayLike, lo: float, hi: float,
    grad: bool = True,
) -> Steps:
    """Steps of length ``tau`` from speed ``v0 > 0`` under acceleration ``a`` and
    ``b = g tan(phi)``, the speed kept within ``[lo, hi]`` (see :func:`next_speed`)."""
    v0, a, b, tau = (np.asarray(q, dtype=float) for q in np.broadcast_arrays(v0, a, b, tau))
    held = ((a > 0.0) & (v0 >= hi)) | ((a < 0.0) & (v0 <= lo))
    ae = np.where(held, 0.0, a)
    moving = ~held & (np.abs(ae) > 1e-12)  # slower: within 1e-12 tau of v0, never clamped
    lim = np.where(ae > 0.0, hi, lo)
    a_safe = np.where(moving, ae, 1.0)
    hit = np.where(moving, (lim - v0) / a_safe, np.inf)
    clamped = moving & (hit < tau)
    tr = np.where(clamped, hit, tau)  # the ramp's duration
    tc = tau - tr  # then at the limit
    v1 = np.where(clamped, lim, v0 + ae * tr)
    xr, dxr = log_ratio(ae * tr / v0)
    big_l = tr / v0 * xr  # l(ramp end)
    c = 2.0 * ae + 1j * b
    w = c * big_l
    f, df = phi1(w)
    move_r = v0 * v0 * big_l * f
    turn_r = b * big_l
    remainder = bool(clamped.any())
    if remainder:
        lc = tc / v1
        wc = 1j * b * lc
        fc, dfc = phi1(wc)
        move_c = v1 * v1 * lc * fc
        rot = np.exp(1j * turn_r)
        move = move_r + rot * move_c
        turn = turn_r + b * lc
    else:  # no step reaches a speed limit: the ramp is all
        move, turn = move_r, turn_r
    if not grad:
        return Steps(move, turn, v1, None, None, None)
    one = np.ones_like(v0)
    zero = np.zeros_like(v0)
    m = np.where(held, 0.0, 1.0)  # d ae / d a
    # d(ramp duration) / d(v0, a): nonzero only when the ramp stops at the limit
    dtr_v = np.where(clamped, -1.0 / a_safe, 0.0)
    dtr_a = np.where(clamped, -tr / a_safe, 0.0)
    dv1_v = np.where(clamped, 0.0, one)
    dv1_a = np.where(clamped, 0.0, m * tr)
    # L = l(tr; v0, ae): partials at fixed tr, then through tr
    l_t = 1.0 / v1
    l_v = -tr / (v0 * v1) + l_t * dtr_v
    l_a = m * (tr / v0) ** 2 * dxr + l_t * dtr_a
    ew = f * w + 1.0  # e^w
    j_l = v0 * v0 * ew
    j_c = v0 * v0 * big_l * big_l * df
    dmr = np.stack([2.0 * v0 * big_l * f + j_l * l_v, j_l * l_a + 2.0 * m * j_c, 1j * j_c], -1)
    dtr_turn = np.stack([b * l_v, b * l_a, big_l], -1)
    d_speed = np.stack([dv1_v, dv1_a, zero], -1)
    if not remainder:
        return Steps(move, turn, v1, dmr, dtr_turn, d_speed)
    # the constant-speed remainder: lc = tc / v1, tc = tau - tr
    lc_v = (-dtr_v - lc * dv1_v) / v1
    lc_a = (-dtr_a - lc * dv1_a) / v1
    ewc = fc * wc + 1.0
    jc_l = v1 * v1 * ewc
    jc_v1 = 2.0 * v1 * lc * fc
    dmc = np.stack([jc_v1 * dv1_v + jc_l * lc_v, jc_v1 * dv1_a + jc_l * lc_a,
                    1j * v1 * v1 * lc * lc * dfc], -1)
    d_move = dmr + rot[..., None] * (1j * move_c[..., None] * dtr_turn + dmc)
    d_turn = dtr_turn + np.stack([b * lc_v, b * lc_a, lc], -1)
    return Steps(move, turn, v1, d_move, d_turn, d_speed)


def exact_rollout(
    north: float, east: float, speed: float, course: float, accel: FloatArray,
    bank: FloatArray, dt: float, lo: float, hi: float, jacobian: bool = True,
) -> tuple[ComplexArray, FloatArray, FloatArray, ComplexArray | None, FloatArray | None,
           FloatArray | None]:
    """The exact model over a horizon: controls ``accel``, ``bank`` (H,) on steps
    0..H-1, then one level step H at constant speed. Positions ``p_0..p_{H+1}`` (complex),
    speeds and courses ``0..H``, and (with ``jacobian``) their derivatives wrt the packed
    controls ``[a_0..a_{H-1}, phi_0..phi_{H-1}]``: (H+2, 2H) complex, (H+1, 2H) twice."""
    h = accel.shape[0]
    tb = np.append(np.tan(bank), 0.0)
    acc = [*accel.tolist(), 0.0]
    bb = (G * tb).tolist()
    v = [max(speed, 1e-3)]
    steps = []
    for j in range(h + 1):  # scalar steps: numpy costs more than these few numbers
        steps.append(exact_step(v[j], acc[j], bb[j], dt, lo, hi))
        v.append(steps[-1][2])
    st = Steps(np.array([s[0] for s in steps]), np.array([s[1] for s in steps]),
               np.array(v[1:]), np.array([s[3] for s in steps]),
               np.array([s[4] for s in steps]), np.array([s[5] for s in steps]))
    th = course + np.concatenate([[0.0], np.cumsum(st.turn[:h])])
    rot = np.exp(1j * th)
    pos = complex(north, east) + np.concatenate([[0.0], np.cumsum(rot * st.move)])
    vv = np.array(v[:h + 1])
    if not jacobian:
        return pos, vv, th, None, None, None
    assert st.d_move is not None and st.d_turn is not None and st.d_speed is not None
    n = 2 * h
    idx = np.arange(h)
    dv = np.zeros((h + 1, n))
    for j in range(h):
        dv[j + 1] = st.d_speed[j, 0] * dv[j]
        dv[j + 1, j] += st.d_speed[j, 1]
    dbank = G * (1.0 + tb[:h] * tb[:h])  # d b / d phi
    dturn = st.d_turn[:h, 0, None] * dv[:h]
    dturn[idx, idx] += st.d_turn[:h, 1]
    dturn[idx, h + idx] += st.d_turn[:h, 2] * dbank
    dth = np.zeros((h + 1, n))
    dth[1:] = np.cumsum(dturn, axis=0)
    dmove = (1j * st.move)[:, None] * dth + st.d_move[:, 0, None] * dv
    dmove[idx, idx] += st.d_move[:h, 1]
    dmove[idx, h + idx] += st.d_move[:h, 2] * dbank
    dpos = np.zeros((h + 2, n), dtype=complex)
    dpos[1:] = np.cumsum(rot[:, None] * dmove, axis=0)
    return pos, vv, th, dpos, dv, dth


def exact_arcs(
    positions: ComplexArray, speeds: FloatArray, courses: FloatArray, accel: FloatArray,
    bank: FloatArray, offsets: FloatArray, lo: float, hi: float,
    derivs: tuple[ComplexArray, FloatArray, FloatArray] | None = None,
) -> tuple[ComplexArray, ComplexArray | None]:
    """Points flown at ``offsets`` (M,) into each step j = 0..H of an exact rollout
    (``positions`` p_0..p_H, ``speeds``, ``courses`` (..., H+1); ``accel``, ``bank``
    (..., H), step H level): shape (..., H+1, M). With ``derivs`` (the rollout's
    d positions, d speeds, d courses wrt the 2H controls; one plan only) also their
    derivatives (H+1, M, 2H)."""
    h = accel.shape[-1]
    zeros = np.zeros((*accel.shape[:-1], 1))
    a = np.concatenate([accel, zeros], axis=-1)
    tb = np.concatenate([np.tan(bank), zeros], axis=-1)
    st = exact_steps(speeds[..., None], a[..., None], G * tb[..., None], offsets, lo, hi,
                     derivs is not None)
    rot = np.exp(1j * courses)[..., None]
    pts = positions[..., :h + 1, None] + rot * st.move
    if derivs is None:
        return pts, None
    assert st.d_move is not None
    dpos, dv, dth = derivs
    idx = np.arange(h)
    dmove = ((1j * st.move)[..., None] * dth[:, None, :]
             + st.d_move[..., 0, None] * dv[:, None, :])
    dmove[idx, :, idx] += st.d_move[:h, :, 1]
    dmove[idx, :, h + idx] += st.d_move[:h, :, 2] * (G * (1.0 + tb[:h] * tb[:h]))[:, None]
    return pts, dpos[:h + 1, None, :] + rot[..., None] * dmove
