"""The ground target's truth: constant velocity with white acceleration (2)-(3), or a
road path, drawn from the run's target stream."""

from __future__ import annotations

import math

import numpy as np

from companion.types import FloatArray
from sim_autopilot.world.scenario import Scenario


class TargetTruth:
    """The ground target: constant velocity + white acceleration (2)-(3), or a road path.

    The state is kept in python floats, and :meth:`advance` integrates many physics steps
    at once (nothing reads the target between them): the noise comes from the target's
    stream in blocks, which a Generator draws in the same sequence however they are
    grouped, and the steps' sums are taken in the same order (``np.add.accumulate``), so
    the result is the step-by-step one to the last bit.
    """

    #: Physics steps of target noise drawn at a time.
    NOISE_BLOCK = 512
    #: From this many steps on :meth:`advance` works on arrays, below it in a loop.
    VECTOR_STEPS = 8

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        t = scenario.target
        self._rng = rng
        self._noise: FloatArray = np.empty(0)
        self._k = 0  # next unused draw in _noise
        self._chol: tuple[float, float, float, float] | None = None  # (dt, l11, l21, l22)
        self._path: FloatArray | None = None
        if t.path is not None:
            self._path = np.asarray(t.path, dtype=float)
            seg = np.diff(self._path, axis=0)
            self._cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
            self._speed = float(t.speed or 0.0)
            self._set(self._path[0, 0], self._path[0, 1], 0.0, 0.0)
            self._s = 0.0
            self._update_path_state()
        else:
            assert t.north is not None and t.east is not None
            self._set(t.north, t.east, t.vel_north, t.vel_east)
            self._q = float(t.accel_noise_std)

    def _set(self, n: float, e: float, vn: float, ve: float) -> None:
        self._n, self._e, self._vn, self._ve = float(n), float(e), float(vn), float(ve)

    @property
    def state(self) -> FloatArray:
        """(north, east, vel_north, vel_east), a copy."""
        return np.array([self._n, self._e, self._vn, self._ve])

    @property
    def position(self) -> FloatArray:
        return np.array([self._n, self._e])

    def _update_path_state(self) -> None:
        assert self._path is not None
        s = min(self._s, self._cum[-1])
        k = int(np.searchsorted(self._cum, s, side="right") - 1)
        k = min(k, len(self._path) - 2)
        seg = self._path[k + 1] - self._path[k]
        length = float(np.hypot(*seg))
        u = seg / length if length > 0 else np.zeros(2)
        pos = self._path[k] + u * (s - self._cum[k])
        vel = u * self._speed if self._s < self._cum[-1] else (0.0, 0.0)  # moving, or stopped
        self._set(pos[0], pos[1], vel[0], vel[1])

    def _draws(self, n: int) -> FloatArray:
        """The next ``n`` standard normals of the target's stream."""
        k = self._k
        if k + n > len(self._noise):
            fresh = self._rng.standard_normal(max(4 * self.NOISE_BLOCK, n))
            self._noise = np.concatenate([self._noise[k:], fresh])
            k = 0
        self._k = k + n
        return self._noise[k:k + n]

    def _factor(self, dt: float) -> tuple[float, float, float]:
        """Cholesky factor (l11, l21, l22) of the white-acceleration noise over ``dt``."""
        chol = self._chol
        if chol is None or chol[0] != dt:
            q = self._q
            c11, c12, c22 = q * q * dt**3 / 3.0, q * q * dt**2 / 2.0, q * q * dt
            l11 = math.sqrt(c11)
            l21 = c12 / l11
            l22 = math.sqrt(max(c22 - l21 * l21, 0.0))
            chol = self._chol = (dt, l11, l21, l22)
        return chol[1], chol[2], chol[3]

    def step(self, dt: float) -> None:
        """Advance by one physics step ``dt``."""
        self.advance(dt, 1)

    def advance(self, dt: float, steps: int) -> None:
        """Advance by ``steps`` physics steps of ``dt``: exactly ``steps`` calls of
        :meth:`step`. Constant velocity with the exact discretisation of white
        acceleration noise over dt, per axis, or along the path at its speed."""
        if self._path is not None:
            for _ in range(steps):
                self._s += self._speed * dt
            self._update_path_state()
            return
        w = self._draws(4 * steps).reshape(steps, 4)
        if self._q > 0.0:
            l11, l21, l22 = self._factor(dt)
        else:
            l11 = l21 = l22 = 0.0  # the step adds exact zeros
        if steps < self.VECTOR_STEPS:
            n, e, vn, ve = self._n, self._e, self._vn, self._ve
            for w0, w1, w2, w3 in w.tolist():
                n += vn * dt + l11 * w0
                e += ve * dt + l11 * w1
                vn += l21 * w0 + l22 * w2
                ve += l21 * w1 + l22 * w3
            self._set(n, e, vn, ve)
            return
        # The loop's sums in its order: v_k = v_{k-1} + dv_k, p_k = p_{k-1} + (v_{k-1} dt + dp_k).
        acc = np.add.accumulate
        vn_seq = acc(np.concatenate([[self._vn], l21 * w[:, 0] + l22 * w[:, 2]]))
        ve_seq = acc(np.concatenate([[self._ve], l21 * w[:, 1] + l22 * w[:, 3]]))
        n_end = acc(np.concatenate([[self._n], vn_seq[:-1] * dt + l11 * w[:, 0]]))[-1]
        e_end = acc(np.concatenate([[self._e], ve_seq[:-1] * dt + l11 * w[:, 1]]))[-1]
        self._set(n_end, e_end, vn_seq[-1], ve_seq[-1])
