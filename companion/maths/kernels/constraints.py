"""The constrained policy's constraints in the exact model, compiled: the twin of
:meth:`companion.guidance.policies.constrained.ConstrainedPolicy.constraints` (through
:func:`companion.maths.arcs.exact_rollout` and :func:`~companion.maths.arcs.exact_arcs`)
and of :func:`companion.guidance.policies.escape.clearances`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.maths.exact_step import G
from companion.maths.jit import jit
from companion.maths.kernels.arcs import store_step
from companion.maths.kernels.layout import DT, E0, HI, LO, N0, TH0, V0, WE, WN


@jit
def exact_constraints(z: Any, st: Any, c0: Any, maps: Any, per_step: int, out: Any,
                      jac: Any) -> None:
    """See :func:`exact_clearances` (this is it without the distances)."""
    exact_clearances(z, st, c0, maps, per_step, out, jac, np.empty(0))


@jit
def start_clearances(starts: Any, st: Any, c0: Any, maps: Any, per_step: int) -> Any:
    """For each plan (row of ``starts``) the least first-order distance (m, negative
    inside) of its points to the zones: :func:`companion.guidance.policies.escape.clearances`
    ``.min(axis=1)`` in the exact model, in one call."""
    h = starts.shape[1] // 2
    rows = maps.shape[0] * (h + (h + 1) * per_step)
    out = np.empty(rows)
    jac = np.empty((rows, starts.shape[1]))
    dist = np.empty(rows)
    best = np.empty(starts.shape[0])
    for k in range(starts.shape[0]):
        exact_clearances(starts[k], st, c0, maps, per_step, out, jac, dist)
        best[k] = dist.min() if rows > 0 else math.inf
    return best


@jit
def exact_clearances(z: Any, st: Any, c0: Any, maps: Any, per_step: int, out: Any,
                     jac: Any, dist: Any) -> None:
    """The constrained policy's constraints in the exact model
    (:meth:`~companion.guidance.policies.constrained.ConstrainedPolicy.constraints`):
    ``|A_k (q - c_k(t_q))| - 1`` for every zone k (centre ``c0[k]`` at the decision
    time, map and velocity ``maps[k]``) and every point q, the waypoints p_2..p_{H+1}
    then ``per_step`` points on the arc of each step j = 0..H, into ``out`` and their
    Jacobian wrt ``z`` into ``jac`` (rows zone by zone). Forward mode through the
    rollout, as :func:`companion.maths.arcs.exact_rollout` and
    :func:`~companion.maths.arcs.exact_arcs`. With ``dist`` (not empty) also each
    point's first-order distance (m), as :func:`start_clearances`."""
    h = z.shape[0] // 2
    n = 2 * h
    dt, lo, hi = st[DT], st[LO], st[HI]
    wn, we = st[WN], st[WE]
    npts = h + (h + 1) * per_step
    q = np.empty(npts, dtype=np.complex128)
    dq = np.zeros((npts, n), dtype=np.complex128)
    tq = np.empty(npts)
    sc = np.empty((1, 4), dtype=np.complex128)
    sr = np.empty((1, 7))
    dv = np.zeros(n)
    dth = np.zeros(n)
    dpos = np.zeros(n, dtype=np.complex128)
    dmove = np.empty(n, dtype=np.complex128)
    v = st[V0] if st[V0] > 1e-3 else 1e-3
    th = st[TH0]
    pos = complex(st[N0], st[E0])
    for j in range(h + 1):
        a = z[j] if j < h else 0.0
        tb = math.tan(z[h + j]) if j < h else 0.0
        b = G * tb
        dbank = G * (1.0 + tb * tb)
        rot = complex(math.cos(th), math.sin(th))
        for k in range(per_step):  # points inside step j, cut short at s = T (k+1)/M
            s = dt * (k + 1) / per_step
            store_step(v, a, b, s, lo, hi, sc, sr, 0)
            r = h + j * per_step + k
            q[r] = pos + rot * sc[0, 0]
            tq[r] = j * dt + s
            for c in range(n):
                dmove[c] = 1j * sc[0, 0] * dth[c] + sc[0, 1] * dv[c]
            if j < h:
                dmove[j] += sc[0, 2]
                dmove[h + j] += sc[0, 3] * dbank
            for c in range(n):
                dq[r, c] = dpos[c] + rot * dmove[c]
        store_step(v, a, b, dt, lo, hi, sc, sr, 0)
        for c in range(n):
            dmove[c] = 1j * sc[0, 0] * dth[c] + sc[0, 1] * dv[c]
        if j < h:
            dmove[j] += sc[0, 2]
            dmove[h + j] += sc[0, 3] * dbank
        pos = pos + rot * sc[0, 0]
        for c in range(n):
            dpos[c] += rot * dmove[c]
        if j < h:
            for c in range(n):
                dth[c] += sr[0, 2] * dv[c]
                dv[c] = sr[0, 5] * dv[c]
            dth[j] += sr[0, 3]
            dth[h + j] += sr[0, 4] * dbank
            dv[j] += sr[0, 6]
            th += sr[0, 0]
            v = sr[0, 1]
        if j >= 1:  # p_{j+1}, a waypoint from p_2 on
            r = j - 1
            q[r] = pos
            tq[r] = (j + 1) * dt
            for c in range(n):
                dq[r, c] = dpos[c]
    for r in range(npts):  # the wind's drift: the points move with the air
        q[r] += complex(wn * tq[r], we * tq[r])
    for k in range(maps.shape[0]):
        a00, a01, a10, a11 = maps[k, 0], maps[k, 1], maps[k, 2], maps[k, 3]
        for r in range(npts):
            rx = q[r].real - (c0[k, 0] + maps[k, 4] * tq[r])
            ry = q[r].imag - (c0[k, 1] + maps[k, 5] * tq[r])
            px = a00 * rx + a01 * ry
            py = a10 * rx + a11 * ry
            rho = math.hypot(px, py)
            inv = 1.0 / max(rho, 1e-9)
            gx = (px * a00 + py * a10) * inv
            gy = (px * a01 + py * a11) * inv
            row = k * npts + r
            out[row] = rho - 1.0
            if dist.shape[0] > 0:  # the first-order distance (m): (rho - 1) / |grad rho|
                dist[row] = (rho - 1.0) / max(math.hypot(gx, gy), 1e-12)
            for c in range(n):
                jac[row, c] = gx * dq[r, c].real + gy * dq[r, c].imag
